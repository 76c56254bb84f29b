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
from data_prep.flow_walk import follow, outwards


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
    pos = np.zeros((q_n, 2), np.float32)
    alive = np.zeros(q_n, bool)
    last = np.zeros(q_n, np.float32)
    # one walk reads each flow once for both disagreements
    for step in outwards(qt, n):
        pos[step.begin] = queries[step.begin, 1:]
        alive[step.begin] = True
        last[step.begin] = 0.0
        rows, f, m = step.rows, flow(step.t, step.nxt), mask(step.t, step.nxt)
        # one step from the fitted position of frame t, where the flow's check passes
        here = tracks[rows, step.t]
        ok = warp_sample(m.astype(np.float32), here[None])[0] > 0.5
        moved = here + warp_sample(f, here[None])[0]
        miss = np.linalg.norm(tracks[rows, step.nxt] - moved, axis=1)
        step_err[rows, step.nxt] = np.where(ok, miss, 0.0)
        # the chain from the query; once a link fails, its last disagreement is carried on
        live = rows[alive[rows]]
        if len(live):
            pos[live], alive[live] = follow(pos[live], f, m)
            kept = live[alive[live]]
            last[kept] = np.linalg.norm(tracks[kept, step.nxt] - pos[kept], axis=1)
        chain_err[rows, step.nxt] = last[rows]
    return chain_err, step_err


def confidence(chain_err: np.ndarray, step_err: np.ndarray, scale_px: float) -> np.ndarray:
    """(Q, T) float32 in [0, 1]: ``exp(-max(chain_err, step_err) / scale_px)``."""
    if not scale_px > 0:
        raise ValueError(f"confidence scale: expected pixels > 0, found {scale_px}")
    return np.exp(-np.maximum(chain_err, step_err) / scale_px).astype(np.float32)
