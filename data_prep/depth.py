"""Weight-free depth priors.

- ``constant``: every pixel at the same depth.
- ``motion``: a pseudo-depth from motion layers. Each frame's flow to its neighbour is
  explained by one homography (the dominant, usually background, motion, fitted with
  RANSAC); pixels whose flow departs from it are taken as an independently moving layer and
  placed nearer the camera. Foreground subjects are usually both, and separating them from
  the background in depth lets the deformation carry them without colliding.
"""

from __future__ import annotations

from typing import Callable

import cv2
import numpy as np

from data_prep.flow import pixel_grid


def dominant_motion_residual(flow: np.ndarray, step: int, ransac_px: float) -> np.ndarray:
    """(H, W) distance between each pixel's flow target and the dominant homography's."""
    h, w = flow.shape[:2]
    grid = pixel_grid(h, w)
    step = max(1, min(step, min(h, w) // 4))  # at least 16 samples for RANSAC
    src = grid[::step, ::step].reshape(-1, 2)
    dst = (grid + flow)[::step, ::step].reshape(-1, 2)
    hom, _ = cv2.findHomography(src, dst, cv2.RANSAC, ransac_px)
    if hom is None:
        return np.zeros((h, w), np.float32)
    pred = cv2.perspectiveTransform(grid.reshape(-1, 1, 2), hom).reshape(h, w, 2)
    return np.linalg.norm(grid + flow - pred, axis=-1).astype(np.float32)


def motion_depth(n_frames: int, flow: Callable[[int, int], np.ndarray], far: float, near: float,
                 residual_px: float, blur_px: float, step: int = 8) -> np.ndarray:
    """(T, H, W) float32 pseudo-depth: ``far`` for the dominant motion, down to ``near`` where
    the flow departs from it by more than ``residual_px`` (smoothed by ``blur_px``)."""
    out = []
    for i in range(n_frames):
        f = np.asarray(flow(i, i + 1 if i + 1 < n_frames else i - 1), np.float32)
        moving = (dominant_motion_residual(f, step, residual_px) > residual_px).astype(np.float32)
        k = int(2 * round(blur_px) + 1)
        soft = cv2.GaussianBlur(moving, (k, k), blur_px)
        out.append(far - (far - near) * soft)
    return np.stack(out).astype(np.float32)
