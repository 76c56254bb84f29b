"""Evenly spread indices: which of many items a figure, an overlay or a recording shows."""

from __future__ import annotations

import numpy as np


def evenly_spaced(n: int, k: int) -> np.ndarray:
    """Indices of at most ``k`` of ``n`` items, evenly spread over them, first and last
    included (all of them when ``n <= k``): the tracks an overlay or a recording draws."""
    if n <= k:
        return np.arange(n)
    return np.linspace(0, n - 1, k).round().astype(int)
