"""A confidence per point and frame: the fit's own estimate of its error, from the flows it
was fitted to.

Two disagreements say that a fitted position is wrong, each in working pixels:

- with the chain: from its query, the point is also chained through the scene's
  consecutive flows, for as long as every link passes its forward-backward check. While
  it does, the chain is a second, independent answer from the same flows (and where its
  checks pass it is within 4 px of the truth in nine cases out of ten); a fit that
  strays from it has lost the motion there. Once the chain's check fails, its last
  disagreement is carried on (a point lost before an occlusion is not found by
  vanishing).
- with one step of flow: the fitted position against the previous frame's fitted position
  (towards the query) moved by that frame's consecutive flow, where the flow passes its
  check there: a fit that lags a fast object misses every step.

``confidence = exp(-max(both) / scale)``, 1 at the query frame. The scale and the
threshold below which a point counts as not visible are ``InferenceConfig`` fields
(``confidence_px``, ``min_confidence``).
"""

from __future__ import annotations

import numpy as np

from data_prep.flow import warp_sample


def flow_disagreements(tracks: np.ndarray, queries: np.ndarray, flow, mask
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(Q, T) chain and one-step disagreements (working pixels; 0 at the query frame and
    where no consistent flow speaks) of (Q, T, 2) fitted tracks of (Q, 3) queries
    (t, x, y), all in working pixels. ``flow(i, j)`` (H, W, 2) and ``mask(i, j)`` (H, W)
    bool are the consecutive flows and their checks (``data_prep.scene.Scene.flow`` and
    ``.mask``)."""
    q_n, n = tracks.shape[:2]
    qt = np.round(queries[:, 0]).astype(np.int64)
    chain_err = np.zeros((q_n, n), np.float32)
    step_err = np.zeros((q_n, n), np.float32)
    for direction in (1, -1):
        pos = np.zeros((q_n, 2), np.float32)
        alive = np.zeros(q_n, bool)
        last = np.zeros(q_n, np.float32)
        order = range(n) if direction == 1 else range(n - 1, -1, -1)
        for t in order:
            start = qt == t
            pos[start] = queries[start, 1:]
            alive[start] = True
            last[start] = 0.0
            nxt = t + direction
            if not 0 <= nxt < n:
                continue
            on = (qt - t) * direction <= 0          # the query is at or before t this way
            if not on.any():
                continue
            rows = np.flatnonzero(on)
            f, m = flow(t, nxt), mask(t, nxt).astype(np.float32)
            h, w = f.shape[:2]
            # one step from the fitted position of frame t
            here = tracks[rows, t]
            ok = warp_sample(m, here[None])[0] > 0.5
            step = here + warp_sample(f, here[None])[0]
            miss = np.linalg.norm(tracks[rows, nxt] - step, axis=1)
            step_err[rows, nxt] = np.where(ok, miss, 0.0)
            # the chain from the query
            live = rows[alive[rows]]
            if len(live):
                p = pos[live]
                link = warp_sample(m, p[None])[0] > 0.5
                moved = p + warp_sample(f, p[None])[0]
                inside = ((moved[:, 0] >= 0) & (moved[:, 0] <= w - 1) & (moved[:, 1] >= 0)
                          & (moved[:, 1] <= h - 1))
                pos[live] = moved
                alive[live] = link & inside
                kept = live[alive[live]]
                last[kept] = np.linalg.norm(tracks[kept, nxt] - pos[kept], axis=1)
            chain_err[rows, nxt] = last[rows]
    return chain_err, step_err


def confidence(chain_err: np.ndarray, step_err: np.ndarray, scale_px: float) -> np.ndarray:
    """(Q, T) float32 in [0, 1]: ``exp(-max(chain_err, step_err) / scale_px)``."""
    if not scale_px > 0:
        raise ValueError(f"confidence scale: expected pixels > 0, found {scale_px}")
    return np.exp(-np.maximum(chain_err, step_err) / scale_px).astype(np.float32)
