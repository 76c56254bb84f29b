"""Chained optical flow: the baseline the tracker has to beat.

From the query frame, positions follow the frame-to-frame flow forwards and backwards; a
point is occluded from its first failed forward-backward check onwards (in that direction).
"""

from __future__ import annotations

import numpy as np

from data_prep.flow import warp_sample
from data_prep.scene import Scene


def chain_flow(scene: Scene, queries: np.ndarray, fb_threshold_px: float = 5.0,
               reference_height: int = 480) -> tuple[np.ndarray, np.ndarray]:
    """Track (Q, 3) queries (t, x, y) in working pixels. Returns (Q, T, 2), (Q, T) bool."""
    n = scene.n_frames
    w, h = scene.size
    thr = fb_threshold_px * h / reference_height
    q = np.asarray(queries, np.float64)
    tracks = np.zeros((len(q), n, 2), np.float32)
    occ = np.zeros((len(q), n), bool)
    qt = q[:, 0].astype(int)
    for direction in (1, -1):
        for t0 in np.unique(qt):
            rows = np.flatnonzero(qt == t0)
            pos = q[rows, 1:].astype(np.float32)
            lost = np.zeros(len(rows), bool)
            tracks[rows, t0] = pos
            t = t0
            while 0 <= t + direction < n:
                nxt = t + direction
                fwd = np.asarray(scene.flow(t, nxt), np.float32)
                bwd = np.asarray(scene.flow(nxt, t), np.float32)
                f = warp_sample(fwd, pos[None])[0]
                moved = pos + f
                back = warp_sample(bwd, moved[None])[0]
                out = (moved[:, 0] < 0) | (moved[:, 0] > w - 1) | (moved[:, 1] < 0) | (moved[:, 1] > h - 1)
                lost |= (np.linalg.norm(f + back, axis=1) > thr) | out
                pos = moved
                tracks[rows, nxt] = pos
                occ[rows, nxt] = lost
                t = nxt
    return tracks, occ
