"""Flow-anchored refinement: the fitted tracks, carried the last few pixels by the
consecutive flows they were fitted to.

Why: measured point by point against the chain of the same consecutive flows
(``ompp eval --against-chain``), the fit is right where the chain's checks fail (48.7%
within 4 px against 12.0% on the 10 dev clips) and as good far from the query, but it
does not reproduce short steps of flow as closely as the flow itself (within 1 px at 1-3
frames from the query: 71.9% against 80.6%). Neither answer is better everywhere; this
module keeps each where it is better.

Walking from the query frame outwards (forwards, then backwards), each point carries an
offset from its fitted track. At every step the refined position is moved by the
consecutive flow; the move is kept only while the flow passes its forward-backward check
there, the point stays in the image and visible (depth test), and the moved position
lands within ``radius`` of the fitted one. The kept offset shrinks by ``decay`` per
frame, so the fit, which does not drift, owns the long range; a failed check puts the
point back on its fitted track, from where the flow carries it again.

``decay = 1`` and an infinite radius is the plain chain, re-anchored on the fit whenever
its check fails; ``decay = 0`` is the fit unchanged.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from data_prep.flow_walk import follow, outwards


class ConsecutiveFlows(NamedTuple):
    """The consecutive flows a refinement follows: ``flow(i, j)`` (H, W, 2) (dx, dy) and
    ``mask(i, j)`` (H, W) bool, their checks (a ``data_prep.scene.Scene`` has both)."""
    flow: Callable[[int, int], np.ndarray]
    mask: Callable[[int, int], np.ndarray]


def refine_with_flow(tracks: np.ndarray, occluded: np.ndarray, queries: np.ndarray, flows,
                     decay: float, radius_px: float) -> np.ndarray:
    """(Q, T, 2) refined tracks (x, y), working pixels, of (Q, T, 2) fitted ``tracks`` of
    (Q, 3) ``queries`` (t, x, y), both in working pixels, with their (Q, T) ``occluded``.
    ``flows`` has the consecutive flows and their checks (``ConsecutiveFlows``, or the
    ``data_prep.scene.Scene`` they come from). ``decay`` in [0, 1] is
    the share of the flow's offset from the fit kept per frame; ``radius_px`` (> 0, may be
    inf) the farthest the flow may take a point from its fitted position. The query frame
    keeps the query's position."""
    if not 0.0 <= decay <= 1.0:
        raise ValueError(f"refinement decay: expected a share in [0, 1], found {decay}")
    if not radius_px > 0:
        raise ValueError(f"refinement radius: expected pixels > 0, found {radius_px}")
    tracks = np.asarray(tracks, np.float32)
    q_n, n = tracks.shape[:2]
    out = tracks.copy()
    qt = np.round(queries[:, 0]).astype(np.int64)
    out[np.arange(q_n), qt] = queries[:, 1:]
    if decay == 0.0:
        return out
    pos = np.zeros((q_n, 2), np.float32)
    for step in outwards(qt, n):
        pos[step.begin] = queries[step.begin, 1:]
        rows = step.rows
        moved, passed = follow(pos[rows], flows.flow(step.t, step.nxt),
                               flows.mask(step.t, step.nxt))
        fitted = tracks[rows, step.nxt]
        offset = moved - fitted
        keep = (passed & ~occluded[rows, step.t] & ~occluded[rows, step.nxt]
                & (np.hypot(offset[:, 0], offset[:, 1]) <= radius_px))
        new = np.where(keep[:, None], fitted + decay * offset, fitted)
        pos[rows] = new
        out[rows, step.nxt] = new
    return out
