"""Fixed pinhole camera (40 degree field of view) and the scene-bound normalisation.

Camera space: X right, Y down, Z forward (depth), in the units of the depth prior.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from ompp.common.device import constant


@dataclass(frozen=True)
class Pinhole:
    """Pinhole camera of a ``width`` x ``height`` frame, principal point at the centre."""

    width: int
    height: int
    fov_deg: float = 40.0

    @property
    def focal(self) -> float:
        return self.width / (2.0 * math.tan(math.radians(self.fov_deg) / 2.0))

    @property
    def centre(self) -> tuple[float, float]:
        return (self.width - 1) / 2.0, (self.height - 1) / 2.0


def unproject(xy: Tensor, depth: Tensor, cam: Pinhole) -> Tensor:
    """Lift pixels to camera space. xy: (N, 2) pixel (x, y); depth: (N,) > 0. Returns (N, 3)."""
    cx, cy = cam.centre
    f = cam.focal
    return torch.stack([(xy[:, 0] - cx) / f * depth, (xy[:, 1] - cy) / f * depth, depth], 1)


def project(points: Tensor, cam: Pinhole, min_depth: float = 1e-6) -> tuple[Tensor, Tensor]:
    """Project (N, 3) camera-space points. Returns pixel (x, y) (N, 2) and depth z (N,)."""
    cx, cy = cam.centre
    f = cam.focal
    z = points[:, 2]
    zs = z.clamp(min=min_depth)
    return torch.stack([points[:, 0] / zs * f + cx, points[:, 1] / zs * f + cy], 1), z


@dataclass(frozen=True)
class SceneBound:
    """Affine map camera space <-> normalised scene space (roughly [-1, 1] per axis)."""

    centre: tuple[float, float, float]
    scale: tuple[float, float, float]

    def normalise(self, points: Tensor) -> Tensor:
        """(N, 3) camera space -> (N, 3) normalised."""
        return (points - constant(self.centre, points)) / constant(self.scale, points)

    def denormalise(self, u: Tensor) -> Tensor:
        """(N, 3) normalised -> (N, 3) camera space."""
        return u * constant(self.scale, u) + constant(self.centre, u)


def scene_bound(points: Tensor, fraction: float) -> SceneBound:
    """Bound of the initial back-projected points, as in the release: per axis, the median
    +- ``fraction`` x the smaller of its two half-ranges.

    An axis with (almost) no extent, such as depth under a constant prior, takes the mean
    scale of the others so that the normalisation stays finite.
    """
    if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] == 0:
        raise ValueError(f"expected (N>0, 3) points, got {tuple(points.shape)}")
    med = points.median(dim=0).values
    half = torch.minimum(med - points.min(dim=0).values, points.max(dim=0).values - med)
    scale = fraction * half
    ok = scale > 1e-6 * scale.max().clamp(min=1e-12)
    if not bool(ok.any()):
        scale = torch.ones(3)
    else:
        scale = torch.where(ok, scale, scale[ok].mean())
    return SceneBound(tuple(med.tolist()), tuple(scale.tolist()))
