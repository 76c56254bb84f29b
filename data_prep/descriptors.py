"""Weight-free dense descriptors: a feature map per frame, the input the long-term match
filters read (``data_prep/match_filters.py``), in place of DINOv2 patch tokens."""

from __future__ import annotations

import cv2
import numpy as np

from ompp.common.errors import OmppInputError


SIZE_PER_STRIDE = 0.5
"""SIFT keypoint size per grid step. SIFT's window is about 6x the size, so 0.5 spans 2-3
cells; a size of 2 strides gave windows so wide that unrelated cells looked alike (cosine
0.98 against 0.98 for the true match, on fine noise)."""


def grid_shape(width: int, height: int, stride: int) -> tuple[int, int]:
    """(w, h) cells of a ``stride``-pixel grid over a frame, at least 1 x 1."""
    if stride < 1:
        raise OmppInputError(f"expected a descriptor stride of at least 1 pixel; got {stride}")
    return max(1, width // stride), max(1, height // stride)


def dense_sift(gray: np.ndarray, stride: int) -> np.ndarray:
    """(h, w, 128) float32 SIFT descriptors of a uint8 frame, one per grid cell.

    Cell (x, y) is centred at pixel ((x + 0.5) W / w - 0.5, (y + 0.5) H / h - 0.5), the
    convention of ``match_filters.patch_to_pixel``; each descriptor's window spans about 2-3 cells.
    Descriptors are centred on the frame's mean: raw SIFT vectors are non-negative, so two
    unrelated patches already have a cosine near 0.5, and the filters' thresholds (set for
    DINOv2 tokens) would call everything similar."""
    g = np.asarray(gray)
    if g.ndim != 2 or g.dtype != np.uint8:
        raise OmppInputError(f"expected a (H, W) uint8 frame; got {g.shape} {g.dtype}")
    hh, ww = g.shape
    w, h = grid_shape(ww, hh, stride)
    xs = (np.arange(w) + 0.5) * ww / w - 0.5
    ys = (np.arange(h) + 0.5) * hh / h - 0.5
    kps = [cv2.KeyPoint(float(x), float(y), SIZE_PER_STRIDE * stride) for y in ys for x in xs]
    _, desc = cv2.SIFT_create().compute(g, kps)
    if desc is None or len(desc) != w * h:
        raise RuntimeError(f"SIFT described {0 if desc is None else len(desc)} of {w * h} cells")
    desc = desc.astype(np.float32)
    return (desc - desc.mean(0)).reshape(h, w, 128)
