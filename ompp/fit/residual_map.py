"""Where the fit is still wrong: a running residual per frame and image cell, and the share
of each pair's draw it earns (issue 40, rung 3).

A fast object that is 1% of a frame's pixels is about 1% of every batch drawn in
proportion to the pools, long after the background is fitted, so the steps go on polishing
what is already right. With ``train.residual_sampling`` = a > 0 the sampler multiplies each
candidate's weight by ``(1 - a) + a * R / mean(R)``, R the running residual of the
candidate's (frame, cell): a cell that misses ten times the frame's mean is drawn about ten
times as often. The loss still weighs every drawn point alike (weights by error were
measured and rejected, ``benchmarks/results/fast_motion/refinement_ladder.md`` section
10, now ``ompp.fit.strategies.HardExampleWeights``): only what is drawn changes.

Determinism: the draw for step s reads the residuals of steps up to s - 2 only, so the
fit draws the same batches whether the next batch is drawn ahead on another thread
(``ompp.fit.prefetch``) or not, and a resumed fit, whose map comes back from the
checkpoint, draws what an uninterrupted one would have.
"""

from __future__ import annotations

import threading

import numpy as np

LAG = 2
"""The draw for step s reads the residuals observed at steps <= s - LAG."""


def cell_shape(width: int, height: int, cell_px: float) -> tuple[int, int]:
    """(rows, columns) of cells ``cell_px`` working pixels wide over a width x height frame
    (at least one of each)."""
    return max(1, int(np.ceil(height / cell_px))), max(1, int(np.ceil(width / cell_px)))


def cell_index(xy: np.ndarray, cell_px: float, shape: tuple[int, int]) -> np.ndarray:
    """(N,) flat cell of each (N, 2) (x, y) working pixel, clipped to the grid."""
    rows, cols = shape
    cx = np.clip((xy[:, 0] / cell_px).astype(np.int64), 0, cols - 1)
    cy = np.clip((xy[:, 1] / cell_px).astype(np.int64), 0, rows - 1)
    return cy * cols + cx


def running_update(residual: np.ndarray, frames: np.ndarray, cells: np.ndarray,
                   errors: np.ndarray, keep: float) -> np.ndarray:
    """The (T, C) running residual after one batch: each (frame, cell) the batch reached
    becomes ``keep * old + (1 - keep) * mean error there``; the others stay. ``frames``,
    ``cells`` (N,) int and ``errors`` (N,) float. Returns a new array."""
    out = residual.copy()
    if len(errors) == 0:
        return out
    flat = frames.astype(np.int64) * residual.shape[1] + cells
    total = np.bincount(flat, weights=errors, minlength=residual.size)
    count = np.bincount(flat, minlength=residual.size)
    hit = count > 0
    view = out.reshape(-1)
    view[hit] = keep * view[hit] + (1 - keep) * total[hit] / count[hit]
    return out


def draw_factor(residual_row: np.ndarray, cells: np.ndarray, share: float) -> np.ndarray:
    """(N,) factor of each candidate's weight from its frame's (C,) running residual:
    ``(1 - share) + share * R[cell] / mean(R)``, 1 everywhere for a frame without residual."""
    mean = float(residual_row.mean())
    if mean <= 0:
        return np.ones(len(cells))
    return (1 - share) + share * residual_row[cells] / mean


class ResidualMap:
    """The running residual (T, C) of a fit, with the observations not yet visible to the
    draws. ``observe`` is called by the fit after each step, ``factors`` by the draws
    (possibly on another thread)."""

    def __init__(self, n_frames: int, size: tuple[int, int], cell_px: float, keep: float,
                 initial: float = 1.0):
        self.cell_px, self.keep = cell_px, keep
        self.shape = cell_shape(size[0], size[1], cell_px)
        self.residual = np.full((n_frames, self.shape[0] * self.shape[1]), initial)
        self._pending: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._lock = threading.Lock()

    def observe(self, step: int, t_src: np.ndarray, xy_src: np.ndarray,
                errors: np.ndarray) -> None:
        """The flow correspondences of step ``step``: source frames (N,), source pixels
        (N, 2) (x, y) and their pixel errors (N,)."""
        with self._lock:
            self._pending[step] = (t_src, cell_index(xy_src, self.cell_px, self.shape),
                                   errors)

    def settle(self, step: int) -> None:
        """Fold in every observation of steps <= ``step`` - LAG, in step order."""
        with self._lock:
            ready = sorted(s for s in self._pending if s <= step - LAG)
            for s in ready:
                t, c, e = self._pending.pop(s)
                self.residual = running_update(self.residual, t, c, e, self.keep)

    def factors(self, frame: int, xy: np.ndarray, share: float) -> np.ndarray:
        """(N,) draw factors of candidates at (N, 2) pixels of ``frame``."""
        return draw_factor(self.residual[frame], cell_index(xy, self.cell_px, self.shape),
                           share)

    def state(self) -> dict:
        """What a checkpoint keeps: the map and the observations not yet folded in."""
        with self._lock:
            return {"residual": self.residual.copy(),
                    "pending": {s: tuple(a.copy() for a in v) for s, v in self._pending.items()}}

    def load_state(self, state: dict) -> None:
        with self._lock:
            self.residual = np.array(state["residual"], np.float64)
            self._pending = {int(s): tuple(np.asarray(a) for a in v)
                             for s, v in state["pending"].items()}
