"""Weight-free depth priors.

- ``constant``: every pixel at the same depth.
- ``motion``: a pseudo-depth from motion layers. Each frame's flow to its neighbour is
  explained by one homography (the dominant, usually background, motion, fitted with
  RANSAC) and optionally by one epipolar geometry (a RANSAC fundamental matrix). Pixels
  whose flow departs from the homography are placed nearer the camera; with the epipolar
  test, those that also depart from the epipolar geometry (an independently moving layer)
  are placed nearer still. Foreground subjects are usually independently moving, and
  separating them from the background in depth lets the deformation carry them: a bijection
  cannot move a region against the background on both of its sides at one depth.

  Why the epipolar test: a homography explains a rotating camera or a planar scene, but a
  translating camera gives static scenery parallax (a near wall and far houses move
  differently), which the homography alone puts in the subject's layer; the epipolar
  geometry accepts parallax. Two frames cannot tell parallax from an object moving along
  the epipolar lines (nor is the fundamental matrix well posed for a rotating camera), so
  such pixels keep the middle layer rather than being sent back to the far one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import cv2
import numpy as np

from data_prep.flow import pixel_grid, vector_length


def _ransac_samples(flow: np.ndarray, step: int, valid: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel grid (H, W, 2) and the (N, 2) sources and flow targets of every ``step``-th
    pixel (where ``valid`` holds), the sample set both RANSAC fits use."""
    h, w = flow.shape[:2]
    grid = pixel_grid(h, w)
    step = max(1, min(step, min(h, w) // 4))  # at least 16 samples for RANSAC
    src = grid[::step, ::step].reshape(-1, 2)
    dst = (grid + flow)[::step, ::step].reshape(-1, 2)
    if valid is not None:
        keep = np.asarray(valid, bool)[::step, ::step].ravel()
        src, dst = src[keep], dst[keep]
    return grid, src, dst


def dominant_motion_residual(flow: np.ndarray, step: int, ransac_px: float) -> np.ndarray:
    """(H, W) distance between each pixel's flow target and the dominant homography's."""
    h, w = flow.shape[:2]
    grid, src, dst = _ransac_samples(flow, step)
    hom, _ = cv2.findHomography(src, dst, cv2.RANSAC, ransac_px)
    if hom is None:
        return np.zeros((h, w), np.float32)
    pred = cv2.perspectiveTransform(grid.reshape(-1, 1, 2), hom).reshape(h, w, 2)
    return vector_length(grid + flow - pred)


def epipolar_residual(flow: np.ndarray, valid: np.ndarray | None, step: int, ransac_px: float
                      ) -> np.ndarray:
    """(H, W) Sampson distance (pixels) of each flow vector to the dominant epipolar geometry,
    a fundamental matrix fitted by RANSAC to every ``step``-th pixel where ``valid`` (H, W)
    holds. Infinite everywhere when no fundamental matrix can be fitted."""
    h, w = flow.shape[:2]
    grid, src, dst = _ransac_samples(flow, step, valid)
    fm = None
    if len(src) >= 8:
        fm, _ = cv2.findFundamentalMat(src, dst, cv2.FM_RANSAC, ransac_px, 0.999)
    if fm is None or fm.shape[0] < 3:
        return np.full((h, w), np.inf, np.float32)
    fm = fm[:3].astype(np.float64)
    ones = np.ones((h * w, 1))
    x1 = np.concatenate([grid.reshape(-1, 2), ones], 1)
    x2 = np.concatenate([(grid + flow).reshape(-1, 2), ones], 1)
    l2, l1 = x1 @ fm.T, x2 @ fm  # epipolar lines in frame 2 and frame 1
    num = np.abs((x2 * l2).sum(1))
    den = np.sqrt(l2[:, 0] ** 2 + l2[:, 1] ** 2 + l1[:, 0] ** 2 + l1[:, 1] ** 2)
    return (num / np.maximum(den, 1e-12)).reshape(h, w).astype(np.float32)


@dataclass(frozen=True)
class MotionLayers:
    """The motion-layer prior's depths and thresholds, in the frames' own pixels.

    far: the depth of the dominant homography's layer; near: where the flow departs from
    it by more than ``residual_px``; independent: where the flow also departs from the
    dominant epipolar geometry by more than ``epipolar_px`` (the test is off at 0; None:
    ``near``). blur_px: the Gaussian smoothing of the layer masks; step: the RANSAC fits'
    pixel stride."""

    far: float
    near: float
    residual_px: float
    blur_px: float
    step: int = 8
    epipolar_px: float = 0.0
    independent: float | None = None


def motion_depth(n_frames: int, flow: Callable[[int, int], np.ndarray], layers: MotionLayers,
                 mask: Callable[[int, int], np.ndarray] | None = None) -> np.ndarray:
    """(T, H, W) float32 pseudo-depth from motion layers (``MotionLayers``): each frame's
    ``flow(i, j)`` (H, W, 2) (dx, dy) to its neighbour split into the dominant
    homography's layer, the departing one and, with the epipolar test, the independently
    moving one. ``mask(i, j)`` gives the reliable flow pixels for the epipolar RANSAC."""
    far, near, residual_px, blur_px = layers.far, layers.near, layers.residual_px, layers.blur_px
    step, epipolar_px = layers.step, layers.epipolar_px
    independent = near if layers.independent is None else layers.independent
    out = []
    k = int(2 * round(blur_px) + 1)
    blur = lambda m: cv2.GaussianBlur(m.astype(np.float32), (k, k), blur_px)
    for i in range(n_frames):
        j = i + 1 if i + 1 < n_frames else i - 1
        f = np.asarray(flow(i, j), np.float32)
        off_plane = dominant_motion_residual(f, step, residual_px) > residual_px
        if epipolar_px > 0:
            valid = np.asarray(mask(i, j)) if mask is not None else None
            off_epi = off_plane & (epipolar_residual(f, valid, step, epipolar_px) > epipolar_px)
        else:
            off_epi = np.zeros_like(off_plane)
        out.append(far - (far - near) * blur(off_plane) - (near - independent) * blur(off_epi))
    return np.stack(out).astype(np.float32)
