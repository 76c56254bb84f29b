"""Tracking queries with a fitted model: ``InferenceConfig``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from data_prep.ranges import (COUNT_MAX, PIXELS_MAX, WEIGHT_MAX, above, at_least,
                              check_fields, fraction, odd)
from ompp.common.units import REFERENCE_HEIGHT


@dataclass(frozen=True)
class InferenceConfig:
    """Tracking queries with a fitted model."""

    SECTION = "inference"
    RANGES = dict(
        eps_d=at_least(0.0, WEIGHT_MAX), eps_rel=at_least(0.0, WEIGHT_MAX),
        cycle_threshold_px=above(0.0, PIXELS_MAX), reference_height=at_least(1, PIXELS_MAX),
        cycle_median_frames=odd(1, 1001), min_depth=above(0.0, WEIGHT_MAX),
        max_off_frame=at_least(0.0, 1000.0), batch_points=at_least(1, COUNT_MAX),
        stream_queries=at_least(1, COUNT_MAX), confidence_px=above(0.0, PIXELS_MAX),
        min_confidence=fraction(), refine_decay=fraction(),
        refine_radius_px=above(0.0, PIXELS_MAX))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)

    occlusion: Literal["depth", "cycle", "depth+cycle", "depth&cycle", "none"] = "depth"
    """How visibility is decided besides leaving the image: the paper's depth test, the
    weight-free cycle test, either of them (``depth+cycle``: occluded if either says so),
    both (``depth&cycle``: occluded only if both say so), or none."""
    depth_test: Literal["absolute", "relative"] = "absolute"
    """The depth test's margin: ``absolute`` (``eps_d`` camera depth units, the release's),
    or ``relative`` (``eps_rel`` of the surface's depth): depth maps of unknown scale, as
    the weight-free motion prior's, give an absolute margin no meaning."""
    eps_d: float = 0.02
    """Depth-test threshold at evaluation, in camera depth units (those of the depth maps:
    metres for a metric prior), as the release (0.02)."""
    eps_rel: float = 0.05
    """Relative depth test: occluded when the point lies behind the surface at its pixel
    by more than this fraction of that surface's depth."""
    cycle_threshold_px: float = 8.0
    """Cycle test: occluded when the round trip misses the query by more than this, at
    ``reference_height``."""
    reference_height: int = REFERENCE_HEIGHT
    """Frame height at which ``cycle_threshold_px`` holds."""
    cycle_median_frames: int = 1
    """Tracking: the round trip's miss is the running median over this many frames (odd; 1:
    none) before the threshold, so a one-frame miss does not flip a track to occluded."""
    min_depth: float = 1e-2
    """A point carried nearer the camera plane than this (camera depth units), behind the
    camera included, or to a non-finite position, is occluded and keeps the position of
    its nearest frame (towards the query) that had a usable one: its projection is
    meaningless (z clamped near 0 sent one query to 1e7 px)."""
    max_off_frame: float = 1.0
    """Output positions are kept within this many frame widths (heights) of the image: a
    point that leaves the frame is occluded there, at a bounded position."""
    batch_points: int = 65_536
    """Points mapped at once during inference."""
    stream_queries: int = 16_384
    """When tracks stream to a file (``ompp track --dense``): queries tracked, then written,
    at a time, so that memory holds one such chunk of tracks, not all of them."""
    confidence_px: float = 16.0
    """Scale of the confidence (``ompp.tracking.confidence``), pixels at ``reference_height``
    rows: a point whose fitted position strays this far from its consistent chain (or
    from one step of flow) has confidence exp(-1)."""
    min_confidence: float = 0.0
    """A point whose confidence is below this is not visible (0: the confidence only
    reports, it hides nothing). Why 0 in every preset: benchmarks/results/config_choices.md."""
    refine_decay: float = 0.9
    """Flow-anchored refinement (``ompp.tracking.refine``): the share of the consecutive
    flow's offset from the fitted track kept per frame (0: the fit's positions unchanged; 1:
    the chain of flows, re-anchored on the fit where its check fails). The flow is more
    precise than the fit near the query, the fit does not drift: 0.9 hands a step of flow
    back to the fit over about ten frames. Measured: benchmarks/results/config_choices.md."""
    refine_radius_px: float = 16.0
    """The refinement follows the flow only while it lands within this many pixels (at
    ``reference_height`` rows) of the fitted position; farther, the point is back on its
    fitted track (a flow that strays that far has most likely slid onto another surface)."""
