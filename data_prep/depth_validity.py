"""Depth validity masks: statistical outlier removal on the back-projected depth map (the
release's, 20 neighbours, std ratio 2.0). Flying pixels at depth edges of a learned depth map
lie far from every surface; long-term matches are kept off them."""

from __future__ import annotations

import cv2
import numpy as np
import torch

from data_prep.weights import optional_module
from ompp.common.camera import Pinhole, unproject


def back_project(depth: np.ndarray, fov_deg: float, stride: int = 1
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The model's pinhole lift (``ompp.common.camera.unproject``) of an (H, W) depth map, every
    ``stride``-th pixel. Returns points (N, 3) (X right, Y down, Z forward) and their
    pixels (N, 2) (x, y)."""
    h, w = depth.shape
    ys, xs = np.mgrid[0:h:stride, 0:w:stride]
    xy = np.stack([xs, ys], -1).reshape(-1, 2)
    z = torch.from_numpy(depth[ys, xs].astype(np.float64).ravel())
    pts = unproject(torch.from_numpy(xy.astype(np.float64)), z, Pinhole(w, h, fov_deg))
    return pts.numpy(), xy


def statistical_inliers(points: np.ndarray, neighbours: int, std_ratio: float) -> np.ndarray:
    """(N,) bool: a point is an inlier when its mean distance to its ``neighbours`` nearest
    points is at most the mean of that distance over all points plus ``std_ratio`` standard
    deviations (the definition of Open3D's ``remove_statistical_outlier``)."""
    spatial = optional_module("scipy.spatial", "the depth validity mask",
                              "install scipy with pip install -e '.[learned]'")
    pts = np.asarray(points, np.float64)
    if len(pts) <= neighbours:
        return np.ones(len(pts), bool)
    dist, _ = spatial.cKDTree(pts).query(pts, k=neighbours + 1)
    mean = dist[:, 1:].mean(1)  # column 0 is the point itself
    return mean <= mean.mean() + std_ratio * mean.std()


def depth_validity(depth: np.ndarray, fov_deg: float, neighbours: int, std_ratio: float,
                   stride: int = 1) -> np.ndarray:
    """(H, W) bool validity of an (H, W) depth map; the outlier test runs on every
    ``stride``-th pixel and the mask is brought back to full size (nearest)."""
    h, w = depth.shape
    pts, _ = back_project(depth, fov_deg, stride)
    ok = statistical_inliers(pts, neighbours, std_ratio)
    gh, gw = len(range(0, h, stride)), len(range(0, w, stride))
    small = ok.reshape(gh, gw).astype(np.uint8)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_NEAREST).astype(bool)


def erode(mask: np.ndarray, radius_px: float) -> np.ndarray:
    """(H, W) bool eroded by a disc of ``radius_px`` (0: unchanged)."""
    r = int(round(radius_px))
    if r <= 0:
        return mask
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    return cv2.erode(mask.astype(np.uint8), k).astype(bool)
