"""Telling a fit that diverges from one that learns, from its flow residual.

A fit that diverges (on a fast clip the flow residual went from 40 to 247 px while other
clips sit at 2-4 px) does so with finite losses, so the non-finite-step guard of
``ompp.fit.training`` never sees it. This watches the mean flow residual over a window of
steps: once it exceeds ``factor`` times the lowest window mean seen at a kept state (and a
floor below which no fit counts as diverged), the fit goes back to that state with smaller
learning rates.
"""

from __future__ import annotations

import math
from collections import deque


class DivergenceWatch:
    """Running window of a per-step residual (pixels) and the lowest window mean kept."""

    def __init__(self, window: int, factor: float, floor_px: float):
        if window < 1 or factor <= 1:
            raise ValueError(f"divergence watch: expected window >= 1 and factor > 1, "
                             f"found {window} and {factor}")
        self.factor = factor
        self.floor_px = floor_px
        self.recent: deque[float] = deque(maxlen=window)
        self.best = math.inf

    def observe(self, residual_px: float) -> None:
        """The next step's residual. The first one, the state the fit started from, is the
        first best: a fit that diverges from its first steps goes back to its start."""
        if math.isinf(self.best):
            self.best = float(residual_px)
        self.recent.append(float(residual_px))

    def mean(self) -> float | None:
        """The window's mean, None until the window is full."""
        if len(self.recent) < (self.recent.maxlen or 1):
            return None
        return sum(self.recent) / len(self.recent)

    def improved(self) -> bool:
        """Whether the window's mean is the lowest so far (then it becomes the best: call
        where the fit keeps a copy of its state)."""
        m = self.mean()
        if m is None or m > self.best:
            return False
        self.best = m
        return True

    def diverged(self) -> bool:
        m = self.mean()
        return m is not None and m > self.floor_px and m > self.factor * self.best

    def restart(self) -> None:
        """After going back to the best state: a fresh window, the same best."""
        self.recent.clear()
