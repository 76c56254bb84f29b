"""The camera and the depth maps: ``CameraConfig``, ``DepthConfig``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from data_prep.ranges import (above, check_fields)


@dataclass(frozen=True)
class CameraConfig:
    """Fixed pinhole camera and the scene-bound normalisation."""

    SECTION = "camera"
    RANGES = dict(fov_deg=above(0.0, 179.0),
                  scene_bound_fraction=above(0.0, 10.0))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)

    fov_deg: float = 40.0
    """Horizontal field of view: ``f = W / (2 tan(fov / 2))``."""
    scene_bound_fraction: float = 0.8
    """Scene bound per axis: median +- fraction * smaller half-range of the initial points."""


@dataclass(frozen=True)
class DepthConfig:
    """Per-frame optimisable depth maps."""

    SECTION = "depth"
    RANGES = dict(map_scale=above(0.0, 1.0))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)

    map_scale: float = 0.3
    """Maps are stored at this fraction of the working image resolution (release 0.3)."""
    optimise: bool = True
    """Whether the depth maps are optimised (False freezes them at the prior)."""
    values: Literal["log", "linear"] = "log"
    """What is optimised: log-depth (ompp; depth stays positive, and a step changes depth
    in proportion to it) or linear depth (the release). Why ours:
    benchmarks/results/config_choices.md."""
    sampling: Literal["bilinear", "nearest"] = "bilinear"
    """Maps area-downsampled from the prior and read bilinearly (ompp), or
    nearest-neighbour resized and read (the release)."""
