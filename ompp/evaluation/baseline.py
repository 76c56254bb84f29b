"""Chained optical flow: the baseline the tracker has to beat.

DIS flow between consecutive frames at the input resolution; from the query frame, positions
follow it forwards and backwards, and a point is occluded from its first failed
forward-backward check onwards (in that direction) or once it leaves the frame.
"""

from __future__ import annotations

import numpy as np

from data_prep.flow import dis_flow, to_gray, warp_sample
from ompp.common.units import REFERENCE_HEIGHT, scaled_threshold

FB_THRESHOLD_PX = 5.0
"""Forward-backward error that counts as a failed check, at ``REFERENCE_HEIGHT`` rows."""


def chain_flow(frames: np.ndarray, queries: np.ndarray, preset: str = "medium",
               fb_threshold_px: float = FB_THRESHOLD_PX, flow_fn=None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Track (Q, 3) queries (t, x, y) through (T, H, W, 3) uint8 frames.

    ``flow_fn(gray_a, gray_b)`` -> (H, W, 2) replaces DIS with ``preset`` when given (for
    comparing flow estimators). Returns tracks (Q, T, 2) float32 in the frames' pixels and
    occluded (Q, T) bool.
    """
    n, h, w = frames.shape[:3]
    thr = scaled_threshold(fb_threshold_px, REFERENCE_HEIGHT, h)
    gray = [to_gray(np.asarray(f)) for f in frames]
    q = np.asarray(queries, np.float64)
    tracks = np.zeros((len(q), n, 2), np.float32)
    occ = np.zeros((len(q), n), bool)
    qt = q[:, 0].astype(int)
    cache: dict[tuple[int, int], np.ndarray] = {}

    def flow(a: int, b: int) -> np.ndarray:
        if (a, b) not in cache:
            cache[(a, b)] = (flow_fn or (lambda x, y: dis_flow(x, y, preset)))(gray[a], gray[b])
        return cache[(a, b)]

    for direction in (1, -1):
        for t0 in np.unique(qt):
            rows = np.flatnonzero(qt == t0)
            pos = q[rows, 1:].astype(np.float32)
            lost = np.zeros(len(rows), bool)
            tracks[rows, t0] = pos
            t = t0
            while 0 <= t + direction < n:
                nxt = t + direction
                f = warp_sample(flow(t, nxt), pos[None])[0]
                moved = pos + f
                back = warp_sample(flow(nxt, t), moved[None])[0]
                out = ((moved[:, 0] < 0) | (moved[:, 0] > w - 1) | (moved[:, 1] < 0)
                       | (moved[:, 1] > h - 1))
                lost |= (np.linalg.norm(f + back, axis=1) > thr) | out
                pos = moved
                tracks[rows, nxt] = pos
                occ[rows, nxt] = lost
                t = nxt
    return tracks, occ
