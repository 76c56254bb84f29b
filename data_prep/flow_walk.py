"""The walk through consecutive flows, written once.

From each point's start frame the walk goes forwards to the last frame, then backwards to
the first, one consecutive flow at a time (``outwards``). One link (``follow``) moves a
position by the flow read there and passes where the flow's forward-backward check passes
there and the moved position stays among the pixel centres, where the next flow has
values (``ompp.common.pixels``). ``chain`` is the plain chain: a point is alive from its
start for as long as every link it followed passed.

Its users: the chained supervision (``data_prep.chain_tracks``), the baseline
(``ompp.evaluation.baseline``), the confidence (``ompp.tracking.confidence``) and the
flow-anchored refinement (``ompp.tracking.refine``, which re-anchors each step on the fit).
All positions are (x, y) pixels of the frames the flows were computed on.
"""

from __future__ import annotations

from typing import Callable, Iterator, NamedTuple

import numpy as np

from data_prep.flow import warp_sample
from ompp.common.pixels import CENTRES, in_frame

Link = Callable[[int, int, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""``link(t, nxt, pos)``: (N, 2) positions of frame t -> (moved (N, 2) in frame nxt,
passed (N,) bool)."""


class Step(NamedTuple):
    """One step of ``outwards``: the points of ``rows`` go from frame ``t`` to ``nxt``;
    ``begin`` (a subset of ``rows``) are those whose walk starts at ``t``."""
    t: int
    nxt: int
    begin: np.ndarray
    rows: np.ndarray


def outwards(start_t: np.ndarray, n_frames: int) -> Iterator[Step]:
    """The steps of a walk of points starting at frames ``start_t`` (Q,) int: forwards
    over t = 0 .. T-2, then backwards over t = T-1 .. 1, each with the rows whose start is
    at or before t in that direction (steps with no such row are left out)."""
    start_t = np.asarray(start_t)
    for direction in (1, -1):
        order = range(n_frames) if direction == 1 else range(n_frames - 1, -1, -1)
        for t in order:
            nxt = t + direction
            if not 0 <= nxt < n_frames:
                continue
            rows = np.flatnonzero((start_t - t) * direction <= 0)
            if len(rows):
                yield Step(t, nxt, np.flatnonzero(start_t == t), rows)


def follow(pos: np.ndarray, flow: np.ndarray, mask: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """One link: positions ``pos`` (N, 2) or (H', W', 2) moved by ``flow`` (H, W, 2)
    (dx, dy) read there, and (N,) or (H', W') bool: the flow's check ``mask`` (H, W)
    passes there and the moved position lies among the pixel centres."""
    grid = pos if pos.ndim == 3 else pos[None]
    passed = warp_sample(mask.astype(np.float32), grid) > 0.5
    moved = grid + warp_sample(flow, grid)
    h, w = flow.shape[:2]
    ok = passed & in_frame(moved, w, h, CENTRES)
    return (moved, ok) if pos.ndim == 3 else (moved[0], ok[0])


def chain_step(pos: np.ndarray, ok: np.ndarray, flow: np.ndarray, mask: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Positions ``pos`` (H', W', 2) one link on (``follow``), and ``ok`` (H', W') bool
    kept where that link passed: a grid of chains advanced together (the pools'
    chained correspondences, ``data_prep.correspondences``)."""
    moved, passed = follow(pos, flow, mask)
    return moved, ok & passed


def scene_link(flow: Callable[[int, int], np.ndarray],
               mask: Callable[[int, int], np.ndarray]) -> Link:
    """The ``Link`` of consecutive flows ``flow(i, j)`` and their checks ``mask(i, j)``
    (a ``data_prep.scene.Scene``'s ``flow`` and ``mask``)."""
    return lambda t, nxt, pos: follow(pos, flow(t, nxt), mask(t, nxt))


def chain(start_t: np.ndarray, start_xy: np.ndarray, n_frames: int, link: Link,
          follow_lost: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Chain points from (Q,) frames ``start_t`` at (Q, 2) positions ``start_xy`` through
    ``link`` (``scene_link``, or a flow of one's own), forwards and backwards.

    Returns xy (Q, T, 2) float32 and alive (Q, T) bool: True at the start frame and, in
    each direction, for as long as every link followed passed. ``follow_lost``: a point
    keeps moving after its first failed link (the baseline reports where the flow takes
    it); without it the walk stops there and xy is 0 on the frames it did not reach."""
    start_t = np.asarray(start_t, np.int64)
    q_n = len(start_t)
    xy = np.zeros((q_n, n_frames, 2), np.float32)
    alive = np.zeros((q_n, n_frames), bool)
    rows_q = np.arange(q_n)
    xy[rows_q, start_t] = start_xy
    alive[rows_q, start_t] = True
    pos = np.zeros((q_n, 2), np.float32)
    ok = np.zeros(q_n, bool)
    for step in outwards(start_t, n_frames):
        pos[step.begin] = start_xy[step.begin]
        ok[step.begin] = True
        rows = step.rows if follow_lost else step.rows[ok[step.rows]]
        if not len(rows):
            continue
        moved, passed = link(step.t, step.nxt, pos[rows])
        pos[rows] = moved
        ok[rows] &= passed
        reached = rows if follow_lost else rows[ok[rows]]
        xy[reached, step.nxt] = pos[reached]
        alive[rows, step.nxt] = ok[rows]
    return xy, alive
