"""Chained optical flow: the baseline the tracker has to beat.

DIS flow between consecutive frames at the input resolution; from the query frame, positions
follow it forwards and backwards, and a point is occluded from its first failed
forward-backward check onwards (in that direction) or once it leaves the frame.
"""

from __future__ import annotations

import numpy as np

from data_prep.flow import dis_flow, to_gray, warp_sample
from data_prep.flow_walk import chain
from ompp.common.pixels import CENTRES, in_frame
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
    cache: dict[tuple[int, int], np.ndarray] = {}

    def flow(a: int, b: int) -> np.ndarray:
        if (a, b) not in cache:
            cache[(a, b)] = (flow_fn or (lambda x, y: dis_flow(x, y, preset)))(gray[a], gray[b])
        return cache[(a, b)]

    def link(t: int, nxt: int, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # the check at the moved position (the flow back from there), not a stored mask
        f = warp_sample(flow(t, nxt), pos[None])[0]
        moved = pos + f
        back = warp_sample(flow(nxt, t), moved[None])[0]
        passed = ~(np.linalg.norm(f + back, axis=1) > thr) & in_frame(moved, w, h, CENTRES)
        return moved, passed

    tracks, alive = chain(q[:, 0].astype(int), q[:, 1:].astype(np.float32), n, link)
    return tracks, ~alive
