"""Sizes of what a recording stores: images and track coordinates scaled down to
``LogConfig.max_side``."""

from __future__ import annotations

import numpy as np


def _scale(size: tuple[int, int], max_side: int) -> float:
    w, h = size
    return min(1.0, max_side / max(w, h))


def _shrink(img: np.ndarray, max_side: int, interpolation: int) -> np.ndarray:
    """An (H, W, ...) image scaled down (never up) so its longer side is at most
    ``max_side``; the size rule that ``_scale`` gives track coordinates."""
    import cv2
    h, w = img.shape[:2]
    s = _scale((w, h), max_side)
    return img if s == 1.0 else cv2.resize(img, (round(w * s), round(h * s)),
                                           interpolation=interpolation)
