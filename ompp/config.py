"""Configuration: frozen, documented dataclasses and the named presets.

Every constant of the paper or the authors' release lives here, or for the preparation in
``data_prep/config.py``, as a named field; the code reads fields, never literals. The CLI
and the notebooks build the same objects, usually via ``preset(name)`` followed by
``with_fields`` (dotted names such as ``prep.flow.max_gap``) or ``with_ablation``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Literal

# the preparation's configs live beside the code that reads them; re-exported so that a
# whole TrackerConfig is built from one module
from data_prep.config import (ChainConfig, DepthPriorConfig, FeatureConfig,  # noqa: F401
                              FlowConfig, MatchConfig, MatchFilterConfig, PrepConfig,
                              VideoConfig)
from data_prep.ranges import (COUNT_MAX, PIXELS_MAX, WEIGHT_MAX, above, at_least,
                              check_fields, describe, fraction, odd)
from ompp.common.errors import OmppInputError
from ompp.common.units import REFERENCE_HEIGHT


@dataclass(frozen=True)
class GridConfig:
    """Multi-resolution temporal (1-D) and spatial (2-D) latent feature grids."""

    SECTION = "grids"
    RANGES = dict(
        temporal_divisor=at_least(1, 10_000), temporal_multipliers=at_least(1, 10_000),
        temporal_channels=at_least(1, 4096), spatial_resolutions=at_least(1, 10_000),
        spatial_channels=at_least(1, 4096), min_resolution=at_least(1, 10_000),
        temporal_init_std=at_least(0.0, 10.0), spatial_init_std=at_least(0.0, 10.0))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)

    temporal_divisor: int = 20
    """Temporal base resolution is ``T // temporal_divisor`` (at least 1)."""
    temporal_multipliers: tuple[int, ...] = (1, 5, 13)
    """Temporal resolutions are the base times these (release: T//20, 5*(T//20), 13*(T//20))."""
    temporal_per_frame: bool = False
    """Add a finest temporal grid with one node per frame (resolution T). The release's
    finest grid has 13 * (T // 20) nodes: 0.65 per frame on long videos, 0.41 on a 32-frame
    clip (the floor), so the code of a frame between two nodes is their mix and motion that
    changes within two or three frames is out of reach. Off: it helped a 600-step fit,
    not a full one (benchmarks/results/config_choices.md)."""
    temporal_channels: int = 16
    """Channels of each temporal grid."""
    spatial_resolutions: tuple[int, ...] = (12, 96)
    """Side of each 2-D spatial grid (one set per coupling block)."""
    spatial_channels: int = 32
    """Channels of each spatial grid."""
    min_resolution: int = 2
    """No grid is coarser than this (the release breaks for T < 20)."""
    temporal_init_std: float = 1e-3
    """Temporal grids start as ``randn * temporal_init_std``."""
    spatial_init_std: float = 1e-4
    """Spatial grids start as ``randn * spatial_init_std``."""


@dataclass(frozen=True)
class DeformConfig:
    """The invertible deformation network between each frame and the canonical space."""

    SECTION = "deform"
    RANGES = dict(
        n_blocks=at_least(1, 64), hidden=at_least(1, 4096), n_control=at_least(2, 256),
        min_increment=above(0.0, 1.0), max_slope=above(1.0, 100.0),
        leaky_slope=at_least(0.0, 1.0), init_output_scale=at_least(0.0, 10.0),
        affine_hidden=at_least(1, 4096), affine_max_log_scale=above(0.0, 20.0))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)
        if self.n_control % 2:
            raise OmppInputError(f"config field 'deform.n_control': expected an even "
                                 f"number (half left, half right of 0), found {self.n_control}")

    block: Literal["cadex++", "affine"] = "cadex++"
    """``cadex++``: piecewise-linear coupling with local latent grids (the paper);
    ``affine``: OmniMotion-style ``z' = k z + b`` from a global MLP (the "No CaDeX++" ablation)."""
    n_blocks: int = 6
    """Number of coupling blocks; masks come from two concatenated permutations of (x, y, z)."""
    hidden: tuple[int, ...] = (56, 28)
    """Hidden widths of each block's tiny MLP (release 112 -> 56 -> 28 -> 10)."""
    n_control: int = 4
    """Inner control points B of the piecewise-linear map (half left, half right of 0)."""
    min_increment: float = 1e-3
    """Added to every knot increment so that no piece degenerates and the inverse stays exact."""
    max_slope: float = 2.0
    """Outer slopes are ``max_slope * sigmoid(.)`` (release: 2*k, in (0, 2))."""
    leaky_slope: float = 0.01
    """Negative slope of the LeakyReLU between MLP layers."""
    init_output_scale: float = 1e-2
    """The last MLP layer starts with weights scaled by this and zero bias, so that a fresh
    block is close to the identity (sigmoid(0) = 0.5 gives knots at +-0.5, +-1, slopes 1)."""
    affine_hidden: tuple[int, ...] = (128, 128)
    """Hidden widths of the global MLP of the affine block."""
    affine_max_log_scale: float = 2.0
    """The affine block's scale is ``exp(affine_max_log_scale * tanh(.))``."""
    impl: Literal["fast", "reference"] = "fast"
    """How the CaDeX++ stack is computed (the same function and parameters either way; see
    ``ompp/model/bijections.py``): ``fast`` (fused first layer, hand-written backward passes) or
    ``reference`` (the direct transcription, kept to measure against). The affine block has
    one implementation."""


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


@dataclass(frozen=True)
class LossConfig:
    """Weights of the loss terms."""

    SECTION = "loss"
    RANGES = dict(
        w_pixel=at_least(0.0, WEIGHT_MAX), w_depth=at_least(0.0, WEIGHT_MAX),
        w_depth_prior=at_least(0.0, WEIGHT_MAX), w_depth_grad=at_least(0.0, WEIGHT_MAX),
        longterm_schedule=at_least(0.0, WEIGHT_MAX * COUNT_MAX),
        longterm_outlier_step=at_least(0, COUNT_MAX),
        longterm_outlier_factor=above(0.0, WEIGHT_MAX), min_depth=above(0.0, WEIGHT_MAX),
        mask_padding_px=at_least(0.0, PIXELS_MAX), w_supervise=at_least(0.0, WEIGHT_MAX),
        w_outlier=at_least(0.0, WEIGHT_MAX), hard_weight_max=at_least(0.0, WEIGHT_MAX),
        flow_outlier_factor=at_least(0.0, WEIGHT_MAX), flow_outlier_min_gap=at_least(1, COUNT_MAX))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)
        steps = [s for s, _ in self.longterm_schedule]
        if any(not isinstance(s, int) for s in steps) or steps != sorted(steps) or (
                steps and steps[0] != 0) or any(w > WEIGHT_MAX for _, w in self.longterm_schedule):
            raise OmppInputError(
                "config field 'loss.longterm_schedule': expected (step, weight) pairs with "
                f"integer steps rising from 0 and weights in [0, {WEIGHT_MAX:g}], found "
                f"{self.longterm_schedule!r}")

    w_pixel: float = 1.0
    """Weight of the L1 pixel position loss."""
    w_depth: float = 100.0
    """lambda_d: |z of the mapped point - optimised depth at the target| (release x100)."""
    w_depth_prior: float = 1.0
    """Weight of the L1 distance of the optimised depth to the prior (part of lambda_reg)."""
    w_depth_grad: float = 1.0
    """Weight of the L2 distance of depth gradients to the prior's (part of lambda_reg)."""
    longterm_schedule: tuple[tuple[int, float], ...] = ((0, 1.0), (1000, 0.1), (2000, 0.01))
    """(from step, weight) of the long-term term (release: 1, then 0.1, then 0.01)."""
    longterm_outlier_step: int = 2000
    """From this step on, long-term matches with error above factor x median are dropped."""
    longterm_outlier_factor: float = 2.0
    """Factor of the median error above which a long-term match is an outlier."""
    mask_invalid: bool = True
    """As the release: predictions nearer the camera plane than ``min_depth`` (|z|, behind
    the camera included) or projected outside the frame by more than ``mask_padding_px``
    leave the pixel term (and, at the camera plane, the depth term); the bounded
    ``outlier`` term pulls them back.
    False: every prediction counts (z clamped at 1e-6), as before; one point behind the
    camera then gives a ~1e8 px term that swamps the batch. Measured:
    benchmarks/results/config_choices.md."""
    min_depth: float = 1e-2
    """|z| below which a prediction is masked (release 1e-2), camera depth units."""
    mask_padding_px: float = 0.0
    """Pixels past the frame edge a prediction may land and still count (release 0)."""
    w_supervise: float = 1.0
    """Weight of the pixel term of tracks from another tracker given as supervision, a part
    of its own beside the flow and long-term parts (appendix C of the paper)."""
    w_outlier: float = 1.0
    """Weight of the outlier term: for masked predictions, the L1 distance in camera space
    between the predicted point and the target lifted with its (detached) optimised depth,
    times focal / target depth (about pixels near the target, but no division by the
    prediction's own z, so it stays bounded). The release computes but does not use one."""
    separate_means: bool = True
    """As the release: the flow and long-term terms are averaged over their own
    correspondences, then weighted (``longterm_schedule``). False: one weighted mean over
    the pooled batch, where the long-term share follows how many matches a batch drew.
    Measured: benchmarks/results/config_choices.md."""
    hard_weight_max: float = 0.0
    """0: plain L1 (the paper). Above 0, each correspondence is weighted by its own error over
    the batch's median error, clipped to [1 / hard_weight_max, hard_weight_max]: a minority
    motion (a foreground object) then pulls as hard as the dominant one."""
    flow_outlier_factor: float = 0.0
    """0: off. Above 0, from ``longterm_outlier_step`` on, a flow correspondence at least
    ``flow_outlier_min_gap`` frames apart whose error exceeds this x the median error of
    the batch's flow correspondences is dropped, as long-term matches are. Off in every
    preset: it lost 4.3 AJ on the ten clips (benchmarks/results/config_choices.md)."""
    flow_outlier_min_gap: int = 2
    """Smallest gap whose flow correspondences ``flow_outlier_factor`` may drop."""


@dataclass(frozen=True)
class TrainConfig:
    """Test-time optimisation."""

    SECTION = "train"
    RANGES = dict(
        iterations=at_least(1, COUNT_MAX), budget_frames=at_least(0, 100_000),
        pairs_per_batch=at_least(1, 1_000_000), points_per_pair=at_least(1, COUNT_MAX),
        longterm_pairs=at_least(0, 1_000_000), longterm_min_points=at_least(1, COUNT_MAX),
        longterm_max_points=at_least(1, COUNT_MAX), longterm_fraction=fraction(),
        lr_deform=above(0.0, 1.0), lr_depth=above(0.0, 1.0), lr_step=at_least(1, COUNT_MAX),
        lr_gamma=above(0.0, 1.0), supervise_pairs=at_least(0, 1_000_000),
        supervise_points=at_least(1, COUNT_MAX), chain_grid_px=above(0.0, PIXELS_MAX),
        chain_every=at_least(1, 100_000), depth_grad_clip=above(0.0, WEIGHT_MAX),
        deform_grad_clip=at_least(0.0, WEIGHT_MAX), pair_sigma=above(0.0, 100_000),
        pair_flat_gaps=at_least(0, 100_000), pair_max_gap=at_least(1, 100_000),
        pair_weight_span=above(0.0, 100_000), curriculum_start=at_least(2, 100_000),
        curriculum_grow=at_least(0, 100_000), curriculum_every=at_least(1, COUNT_MAX),
        seed=at_least(0, 2**32 - 1), checkpoint_every=at_least(0, COUNT_MAX),
        checkpoint_seconds=at_least(0.0, 1e7), max_bad_steps=at_least(1, COUNT_MAX),
        rollback_after=at_least(1, COUNT_MAX), rollback_every=at_least(1, COUNT_MAX),
        diverge_window=at_least(1, COUNT_MAX), diverge_factor=at_least(0.0, WEIGHT_MAX),
        diverge_floor_px=at_least(0.0, PIXELS_MAX), diverge_lr_factor=above(0.0, 1.0),
        diverge_max_returns=at_least(0, 1000))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)
        if self.longterm_min_points > self.longterm_max_points:
            raise OmppInputError(
                f"config field 'train.longterm_min_points' ({self.longterm_min_points}) must "
                f"not exceed train.longterm_max_points ({self.longterm_max_points})")
        if self.diverge_factor and self.diverge_factor <= 1:
            raise OmppInputError(
                "config field 'train.diverge_factor': expected 0 (no watch) or a factor "
                f"above 1, found {self.diverge_factor}")

    iterations: int = 22_000
    """Optimisation steps (of a video of at most ``budget_frames`` frames). Set through
    ``with_fields`` (``--set``, ``--iterations``, the notebooks' control) it scales every step
    schedule with it (``with_iterations``)."""
    budget_frames: int = 0
    """0: ``iterations`` steps whatever the video's length. N > 0: ``iterations`` steps per
    N frames of a longer video, every step schedule scaled alike (``for_frames``): the
    budget per frame of a short clip, not one budget spread thinner over more frames."""
    pairs_per_batch: int = 96
    """Frame pairs per step."""
    points_per_pair: int = 1024
    """Correspondences per frame pair."""
    batch_layout: Literal["stacked", "split"] = "stacked"
    """"stacked" (release): ``pairs_per_batch`` flow pairs x ``points_per_pair``, plus
    ``longterm_pairs`` long-term pairs x b points, b the smallest match count of any
    long-term pair (at least ``longterm_min_points``). "split": one budget of
    ``pairs_per_batch`` pairs, ``longterm_fraction`` of them long-term, each of up to
    ``points_per_pair`` matches (ompp before issue 11). Measured:
    benchmarks/results/config_choices.md."""
    longterm_pairs: int = 96
    """Long-term pairs per step in the "stacked" layout (release 96)."""
    longterm_min_points: int = 4
    """Smallest b of the "stacked" layout (release 4)."""
    longterm_max_points: int = 1024
    """Largest b of the "stacked" layout. The release has no cap, but its filtered DINOv2
    matches number tens per pair; SIFT gives hundreds (blackswan: at least 304 per pair),
    which would make the long-term batch as large as the flow batch."""
    longterm_fraction: float = 0.5
    """"split" layout: fraction of the pairs that come from long-term matches."""
    sample_replace: bool = False
    """False (release): a pair's points are drawn without replacement, with probability
    proportional to 1 / sqrt(count + 1). True: with replacement. Measured:
    benchmarks/results/config_choices.md."""
    lr_deform: float = 3e-3
    """Adam learning rate of the deformation network and its grids."""
    lr_depth: float = 5e-3
    """Adam learning rate of the depth maps."""
    lr_step: int = 5000
    """StepLR period in steps."""
    lr_gamma: float = 0.33
    """StepLR factor."""
    supervise_pairs: int = 32
    """With tracks from another tracker as supervision (``ompp track --supervise``): frame
    pairs per step drawn from them, beside the flow and long-term pairs."""
    supervise_points: int = 256
    """... and points per such pair (tracks visible in both frames)."""
    chain_supervision: bool = False
    """Also fit the scene's own chained flow as supervision (``data_prep/chain_tracks.py``):
    a grid of points chained through the consecutive flows from every ``chain_every``-th
    frame, forwards and backwards, each cut at its first failed forward-backward check.
    The pools hold flow pairs up to ``prep.chain.max_gap`` frames apart; these tracks carry
    the chain's answer across the whole video, drawn through the ``supervise_pairs`` pairs
    of each step like tracks given with ``--supervise``.
    Off in ``cpu``: it helped a short fit and hurt a full one, where a fit that has settled
    is pulled towards the chain's drift (benchmarks/results/config_choices.md)."""
    chain_grid_px: float = 16.0
    """Spacing of the chained grid, pixels at ``REFERENCE_HEIGHT`` rows."""
    chain_every: int = 8
    """A chained grid starts on every this many frames (and on the last)."""
    depth_grad_clip: float = 10.0
    """Gradient-norm clipping of the depth maps (release 10)."""
    deform_grad_clip: float = 0.0
    """Gradient-norm clipping of the deformation network and its grids (0: none, as in the
    release). Its gradient norm differs by 60x between clips (median 1.4 on breakdance,
    82 on libby at the cpu preset), so one threshold clips some clips often and others
    never."""
    pair_sigma: float = 10.0
    """Flow partner frames are drawn with Gaussian weights of this sigma (frames)."""
    pair_flat_gaps: int = 4
    """Gaps 1..pair_flat_gaps are equally likely (release 4)."""
    pair_max_gap: int = 12
    """Largest gap of a flow pair used for fitting."""
    pair_weight_span: float = 12.0
    """Pair weight is ``cos((gap - 1) / pair_weight_span * pi / 3)``."""
    curriculum_start: int = 20
    """The curriculum starts with this many central frames."""
    curriculum_grow: int = 20
    """... and grows by this many frames ..."""
    curriculum_every: int = 100
    """... every this many steps."""
    seed: int = 1234
    """Random seed of initialisation and sampling."""
    checkpoint_every: int = 500
    """Steps between checkpoints in the work folder (0: by time only)."""
    checkpoint_seconds: float = 60.0
    """Also a checkpoint when this many seconds passed since the last one (0: by steps
    only), so a kill never loses more than a minute of fitting."""
    max_bad_steps: int = 20
    """Skipped steps (non-finite loss or gradient) after which fitting stops with an error,
    counted until ``rollback_every`` good steps in a row: a fault that returns a few steps
    after each rollback ends the fit too."""
    rollback_after: int = 5
    """Skipped steps (counted as for ``max_bad_steps``) after which the model and optimiser
    return to the last good state (kept in memory every ``rollback_every`` steps)."""
    rollback_every: int = 100
    """Steps between in-memory copies of the last good state."""
    diverge_window: int = 50
    """Steps over which the flow residual is averaged to tell divergence (``ompp.fit.divergence``).
    """
    diverge_factor: float = 3.0
    """The fit has diverged when that average exceeds this times the lowest one at a kept
    state (every ``rollback_every`` steps): it returns to that state and multiplies its
    learning rates by ``diverge_lr_factor``. 0: no watch."""
    diverge_floor_px: float = 8.0
    """... and exceeds this many pixels (at ``REFERENCE_HEIGHT`` rows; fits that learn sit at
    2-4 px): small residuals that rise are no divergence."""
    diverge_lr_factor: float = 0.5
    """Learning rates are multiplied by this at each return."""
    diverge_max_returns: int = 6
    """A divergence after this many returns stops the fit early at its best state, with a
    warning."""
    prefetch: bool = True
    """Draw the next batch in a background thread while the step runs
    (``ompp.fit.prefetch``): the same batches in the same order, so the fit is unchanged and
    resumes as before (measured gain: benchmarks/results/config_choices.md)."""


RUN_CONTROL_FIELDS = ("checkpoint_every", "checkpoint_seconds", "max_bad_steps",
                      "rollback_after", "rollback_every", "prefetch")
"""TrainConfig fields that steer how a fit is run and saved, not what it computes: they
are left out of the fit's fingerprint, so changing them keeps its checkpoints."""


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


@dataclass(frozen=True)
class LogConfig:
    """Rerun recordings (``ompp.viz.recording``); scalars are logged every step."""

    SECTION = "log"
    RANGES = dict(
        every=at_least(0, COUNT_MAX), track_points=at_least(0, 1_000_000),
        occlusion_grid=at_least(0, 10_000), residual_points=at_least(0, 1_000_000),
        residual_max_px=above(0.0, PIXELS_MAX), trail_frames=at_least(0, 100_000),
        final_tracks=at_least(0, COUNT_MAX), jpeg_quality=at_least(1, 100),
        max_side=at_least(16, PIXELS_MAX), depth_max_side=at_least(4, PIXELS_MAX),
        flush_seconds=at_least(0.0, 1e6))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)

    every: int = 100
    """Steps between snapshots of depth maps, occlusion and tracks (0: none during fitting)."""
    track_points: int = 64
    """Query points (a grid on the first frame) whose tracks the snapshots show."""
    occlusion_grid: int = 32
    """Columns of the grid of middle-frame points whose predicted occlusion is logged."""
    residual_points: int = 256
    """Probe points per frame whose flow residual each snapshot logs (per frame as a bar
    chart, and as points coloured by their miss over the frames): where the fit fails."""
    residual_max_px: float = 16.0
    """Miss (pixels at ``REFERENCE_HEIGHT`` rows) drawn in the residual points' reddest
    colour; none is drawn green."""
    trail_frames: int = 8
    """Frames of track history drawn as a trail."""
    final_tracks: int = 200
    """At most this many of the final tracks are logged (evenly chosen)."""
    jpeg_quality: int = 75
    """JPEG quality of the logged frames."""
    max_side: int = 480
    """Images are logged at most this large (longer side, pixels); tracks are scaled alike."""
    depth_max_side: int = 128
    """Depth maps (prior and snapshots) are logged at most this large: 16-bit depth has no
    image compression in Rerun; at 128x72 a 32-frame snapshot is 0.59 MB before LZ4."""
    flush_seconds: float = 10.0
    """A file recording batches rows this long before writing a chunk."""


@dataclass(frozen=True)
class TrackerConfig:
    """Everything that defines a run."""

    name: str = "custom"
    prep: PrepConfig = field(default_factory=PrepConfig)
    grids: GridConfig = field(default_factory=GridConfig)
    deform: DeformConfig = field(default_factory=DeformConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    depth: DepthConfig = field(default_factory=DepthConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    inference: InferenceConfig = field(default_factory=InferenceConfig)
    log: LogConfig = field(default_factory=LogConfig)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def as_text(self, ranges: bool = False) -> str:
        """Every field as a line ``section.field = value`` (the form ``--set`` takes), the
        preset's name first: what a recording stores to say how it was made. ``ranges``:
        each line ends with its valid values as a comment (``ompp settings``)."""
        def lines(obj, prefix: str):
            for f in dataclasses.fields(obj):
                value = getattr(obj, f.name)
                if dataclasses.is_dataclass(value):
                    yield from lines(value, f"{prefix}{f.name}.")
                elif prefix:
                    valid = describe(type(obj), f.name) if ranges else ""
                    line = f"{prefix}{f.name} = {value!r}"
                    yield f"{line:<48}  # {valid}" if valid else line

        return "\n".join([f"# preset {self.name}", *lines(self, "")]) + "\n"

    def fingerprint(self, *parts: str) -> str:
        """Short hash of the named sub-configs (all when none): keys the on-disk caches."""
        d = self.to_dict()
        if parts:
            d = {p: d[p] for p in parts}
        blob = json.dumps(d, sort_keys=True, default=str).encode()
        return hashlib.sha1(blob).hexdigest()[:12]


def paper() -> TrackerConfig:
    """The authors' release values (22k steps of 96 pairs x 1,024 points, flows up to 16
    frames apart plus chaining, occluded-but-reliable flow for gaps under 3, the depth
    test, every trusted pixel of every pair kept: 22k steps draw hundreds of thousands of
    points per pair). GPU-sized. With ``prep.flow.weights``, ``prep.depth.weights`` and
    ``prep.features.dino_weights`` (RAFT, ZoeDepth, DINOv2) it is the release's pipeline;
    without them its weight-free inputs."""
    return TrackerConfig(name="paper", prep=PrepConfig(
        flow=FlowConfig(max_gap=16, reliable_max_gap=2, pool_points=None),
        chain=ChainConfig(max_gap=16)))


def cpu() -> TrackerConfig:
    """Best accuracy within a few minutes on one CPU core: frames at most 854 px wide,
    direct DIS flows (on frames upscaled to at least 480 rows) up to 8 frames apart chained
    up to 12, the weight-free three-layer motion depth prior, 2,400 steps of 32 pairs x 512
    points, half of them long-term (larger batches cost less per point on a CPU), the
    release's step-based schedules scaled to the shorter run, and occlusion where both the
    relative depth test and the cycle test agree. The measurements behind each choice:
    benchmarks/results/config_choices.md."""
    return TrackerConfig(
        name="cpu",
        # ours, not the release's, for items 1, 2, 3, 5 and 7 of issue 11
        # (benchmarks/results/config_choices.md)
        prep=PrepConfig(video=VideoConfig(max_side=854),
                        flow=FlowConfig(max_gap=8, min_height=480),
                        chain=ChainConfig(max_gap=12, restart=False, rgb_metric="mean-abs"),
                        depth=DepthPriorConfig(method="motion", motion_epipolar_px=1.5),
                        matches=MatchConfig(max_pairs=200, sift_features=1500,
                                            max_pairs_frames=32)),
        loss=LossConfig(longterm_schedule=((0, 1.0), (480, 0.1), (960, 0.01)),
                        longterm_outlier_step=960, mask_invalid=False, separate_means=False),
        train=TrainConfig(iterations=2400, pairs_per_batch=32, points_per_pair=512,
                          batch_layout="split", sample_replace=True,
                          lr_step=1600, pair_max_gap=12, curriculum_every=24,
                          checkpoint_every=200, budget_frames=32),
        # occluded only where the point lies behind its pixel's surface (by 5% of that
        # surface's depth: the motion prior has no scale) and that surface maps elsewhere
        # (why: benchmarks/results/config_choices.md)
        inference=InferenceConfig(occlusion="depth&cycle", depth_test="relative",
                                  eps_rel=0.05, cycle_threshold_px=16.0),
        # a snapshot every 200 steps: 12 in a fit, which keeps a 32-frame recording within
        # its 10 MiB budget (each snapshot holds every frame's depth map)
        log=LogConfig(every=200),
    )


def demo() -> TrackerConfig:
    """``ompp demo``'s settings: ``cpu`` at 600 steps (its schedules scaled) with DIS at full
    resolution (``prep.flow.dis_finest_scale=0``), so that the demo's 16-frame synthetic
    video shows its result within about 3 minutes on one core (figures:
    benchmarks/results/issue21.md)."""
    cfg = with_iterations(dataclasses.replace(cpu(), name="demo"), 600)
    return with_fields(cfg, {"prep.flow.dis_finest_scale": 0})


EXPLORE_STEPS = 300
"""Steps of the ``explore`` preset."""
EXPLORE_POINTS_PER_PAIR = 256
"""Points per pair of the ``explore`` preset (half of ``cpu``'s)."""


def explore() -> TrackerConfig:
    """The notebooks' setting for trying hyperparameters: ``cpu`` at 300 steps (its
    schedules scaled) of half the points, with ``cpu``'s preparation, so a prepared clip
    refits in under a minute on one core. What it costs in accuracy:
    benchmarks/results/config_choices.md."""
    cfg = with_iterations(dataclasses.replace(cpu(), name="explore"), EXPLORE_STEPS)
    return with_fields(cfg, {"train.points_per_pair": EXPLORE_POINTS_PER_PAIR})


def tiny() -> TrackerConfig:
    """Seconds-long settings for tests and smoke runs; not for accuracy."""
    # its schedules are set as they are, not scaled from cpu's (``_with_fields``)
    return _with_fields(dataclasses.replace(cpu(), name="tiny"), {
        "prep.video.max_side": 160, "prep.flow.max_gap": 3, "prep.flow.min_height": 0,
        "prep.chain.max_gap": 4, "prep.matches.sift_features": 300,
        "prep.matches.max_pairs": 20, "grids.spatial_resolutions": (8, 24),
        "train.iterations": 60, "train.pairs_per_batch": 8, "train.points_per_pair": 64,
        "train.checkpoint_every": 20, "train.lr_step": 1000, "train.curriculum_every": 10}, "")


PRESETS = {"paper": paper, "cpu": cpu, "demo": demo, "explore": explore, "tiny": tiny}

ABLATIONS = ("full", "no-depth", "no-longterm", "no-cadex")


def preset(name: str) -> TrackerConfig:
    """The named preset (``paper``, ``cpu``, ``demo``, ``explore`` or ``tiny``)."""
    if name not in PRESETS:
        raise OmppInputError(f"unknown preset {name!r}: expected one of {sorted(PRESETS)}")
    return PRESETS[name]()


def choices(section: type, name: str) -> list[str]:
    """The values a ``Literal`` field of a config dataclass admits (``choices(FlowConfig,
    "method")`` -> ["dis", "raft"]): the CLI's choices, written once, in the config."""
    import typing
    hint = typing.get_type_hints(section)[name]
    values = typing.get_args(hint)
    if typing.get_origin(hint) is not Literal or not values:
        raise TypeError(f"{section.__name__}.{name} is not a Literal field")
    return list(values)


def with_ablation(cfg: TrackerConfig, ablation: str) -> TrackerConfig:
    """The paper's ablations as configuration changes.

    ``no-depth``: constant depth, depth maps frozen, depth losses off;
    ``no-longterm``: no long-term matches; ``no-cadex``: affine coupling blocks.
    """
    if ablation not in ABLATIONS:
        raise OmppInputError(f"unknown ablation {ablation!r}: expected one of {ABLATIONS}")
    if ablation == "no-depth":
        return with_fields(cfg, {"prep.depth.method": "constant", "depth.optimise": False,
                                 "loss.w_depth": 0.0, "loss.w_depth_prior": 0.0,
                                 "loss.w_depth_grad": 0.0})
    if ablation == "no-longterm":
        return with_fields(cfg, {"prep.matches.method": "none", "train.longterm_fraction": 0.0,
                                 "train.longterm_pairs": 0})
    if ablation == "no-cadex":
        return with_fields(cfg, {"deform.block": "affine"})
    return cfg


def with_priors(cfg: TrackerConfig, flow: str | None = None, flow_weights: str | None = None,
                depth: str | None = None, depth_weights: str | None = None,
                matches: str | None = None, dino_weights: str | None = None) -> TrackerConfig:
    """The config with the named inputs (None: keep the preset's); a weights path implies its
    model (``flow_weights`` alone means RAFT). Paths are checked here, before any work; a
    learned model without weights loads its released ones through its library's cache, and
    ``depth_weights`` / ``dino_weights`` may also be Hugging Face model ids."""
    from data_prep.weights import model_reference, weights_file
    r = dataclasses.replace
    p = cfg.prep
    fl = r(p.flow, method=flow or ("raft" if flow_weights else p.flow.method),
           weights=flow_weights or p.flow.weights)
    de = r(p.depth, method=depth or ("zoedepth" if depth_weights else p.depth.method),
           weights=depth_weights or p.depth.weights)
    ma = r(p.matches, method=matches or ("dinov2" if dino_weights else p.matches.method))
    fe = r(p.features, dino_weights=dino_weights or p.features.dino_weights)
    if fl.method == "raft" and fl.weights:
        fl = r(fl, weights=str(weights_file(fl.weights, "RAFT flow", "--flow-weights").resolve()))
    if de.learned() and de.weights:
        de = r(de, weights=model_reference(de.weights, f"{de.method} depth", "--depth-weights"))
    if ma.method == "dinov2" and fe.dino_weights:
        fe = r(fe, dino_weights=model_reference(fe.dino_weights, "DINOv2 matches",
                                                "--dino-weights"))
    return r(cfg, prep=r(p, flow=fl, depth=de, matches=ma, features=fe))


def with_seed(cfg: TrackerConfig, seed: int | None) -> TrackerConfig:
    if seed is None:
        return cfg
    return dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, seed=seed))


def occlusion_fallback(cfg: TrackerConfig) -> tuple[TrackerConfig, str | None]:
    """Under a constant depth prior (the ``paper`` preset without depth weights) every
    surface starts at one depth, so the depth test finds no occluder and calls every point
    visible. Such a config gets the cycle test instead; returns it and a one-line note (None
    when nothing changed)."""
    occ = cfg.inference.occlusion
    if cfg.prep.depth.method != "constant" or "depth" not in occ:
        return cfg, None
    new = dataclasses.replace(cfg, inference=dataclasses.replace(cfg.inference,
                                                                 occlusion="cycle"))
    return new, (f"[config] a constant depth prior gives the {occ!r} occlusion test no "
                 "occluders: using the cycle test (give depth weights, e.g. --depth-weights, "
                 "for the paper's depth test)")


def with_iterations(cfg: TrackerConfig, iterations: int) -> TrackerConfig:
    """The config fitted for ``iterations`` steps with every step-based schedule (learning
    rate steps, long-term weight schedule and outlier start, curriculum growth) scaled by
    the same factor, so that a shorter or longer fit keeps the preset's proportions."""
    if iterations < 1:
        raise OmppInputError(f"iterations: expected at least 1, found {iterations}")
    f = iterations / cfg.train.iterations
    r = dataclasses.replace

    def scaled(n: int) -> int:
        return max(1, round(n * f))

    return r(cfg, train=r(cfg.train, iterations=iterations, lr_step=scaled(cfg.train.lr_step),
                          curriculum_every=scaled(cfg.train.curriculum_every)),
             loss=r(cfg.loss, longterm_schedule=tuple((0 if s == 0 else scaled(s), w)
                                                      for s, w in cfg.loss.longterm_schedule),
                    longterm_outlier_step=scaled(cfg.loss.longterm_outlier_step)))


def for_frames(cfg: TrackerConfig, n_frames: int) -> TrackerConfig:
    """The config that fits a video of ``n_frames`` frames: with ``train.budget_frames``
    set, ``iterations`` per that many frames (``with_iterations``, schedules scaled)."""
    tc = cfg.train
    if tc.budget_frames <= 0 or n_frames <= tc.budget_frames:
        return cfg
    scaled = with_iterations(cfg, round(tc.iterations * n_frames / tc.budget_frames))
    # the scaled config holds its own budget: scaling it again changes nothing
    return dataclasses.replace(scaled, train=dataclasses.replace(scaled.train, budget_frames=0))


def field_value(cfg, name: str):
    """The value at a dotted path (``field_value(cfg, "prep.flow.max_gap")``), the names
    ``with_fields`` takes."""
    value = cfg
    for i, part in enumerate(name.split(".")):
        if not dataclasses.is_dataclass(value) or not hasattr(value, part):
            raise OmppInputError(f"config field {name!r}: no field "
                                 f"{'.'.join(name.split('.')[:i + 1])!r}")
        value = getattr(value, part)
    return value


def with_fields(cfg, values: dict[str, object]):
    """The config with fields named by dotted paths replaced, e.g.
    ``{"train.lr_deform": 1e-3, "prep.flow.max_gap": 6, "grids.spatial_resolutions": (8, 64)}``
    (any depth: ``prep.matches.dino_filters.local_radius``); the notebooks' controls, the
    CLI's ``--set`` and the experiments build their configs this way. Names and value types
    are checked: a typo is an error, not a silently ignored setting.

    ``train.iterations`` means the same here as ``--iterations`` and the notebooks' control:
    the fit's steps with every step schedule scaled to match (``with_iterations``); a
    schedule field set in the same call is taken as given."""
    values = dict(values)
    if isinstance(cfg, TrackerConfig) and "train.iterations" in values:
        steps = _with_fields(cfg, {"train.iterations": values.pop("train.iterations")}, "")
        cfg = with_iterations(cfg, steps.train.iterations)
    return _with_fields(cfg, values, "")


def _with_fields(cfg, values: dict[str, object], prefix: str):
    names = [f.name for f in dataclasses.fields(cfg)]
    nested: dict[str, dict[str, object]] = {}
    direct: dict[str, object] = {}
    for name, value in values.items():
        head, _, rest = name.partition(".")
        full = prefix + name
        if head not in names:
            raise OmppInputError(f"config field {full!r}: {prefix.rstrip('.') or 'the config'} "
                                 f"has no field {head!r}; expected one of {names}")
        sub = getattr(cfg, head)
        if dataclasses.is_dataclass(sub):
            if not rest:
                raise OmppInputError(
                    f"config field {full!r} is a section: expected '{full}.field' with a "
                    f"field of {[f.name for f in dataclasses.fields(sub)]}")
            nested.setdefault(head, {})[rest] = value
        elif rest:
            raise OmppInputError(f"config field {full!r}: {prefix + head} is a value, not a "
                                 "section")
        else:
            direct[head] = _checked(cfg, head, value, full)
    for head, kv in nested.items():
        direct[head] = _with_fields(getattr(cfg, head), kv, f"{prefix}{head}.")
    return dataclasses.replace(cfg, **direct)


BOOL_WORDS = {"true": True, "yes": True, "on": True, "1": True,
              "false": False, "no": False, "off": False, "0": False}
"""How configuration files and shells write booleans; any of them sets a bool field."""


def _as_bool(value):
    if isinstance(value, bool):
        return value
    if isinstance(value, int) and value in (0, 1):
        return bool(value)
    if isinstance(value, str) and value.strip().lower() in BOOL_WORDS:
        return BOOL_WORDS[value.strip().lower()]
    return value


def _checked(cfg, key: str, value, full: str):
    """``value`` as the type of ``cfg.key``, or an error naming what was expected."""
    old = getattr(cfg, key)
    optional = "None" in str(next(f.type for f in dataclasses.fields(cfg) if f.name == key))
    if value is None and optional:
        return None
    if isinstance(old, bool):
        value = _as_bool(value)
        if not isinstance(value, bool):
            raise OmppInputError(f"config field {full!r}: expected true or false (or "
                                 f"yes/no, on/off, 1/0), found {value!r}")
    if isinstance(old, bool) != isinstance(value, bool) or (
            isinstance(old, (int, float)) and not isinstance(old, bool)
            and not isinstance(value, (int, float))) or (
            isinstance(old, tuple) and not isinstance(value, (tuple, list))):
        raise OmppInputError(f"config field {full!r}: expected a value like {old!r}, "
                             f"found {value!r}")
    if isinstance(old, int) and not isinstance(old, bool) and isinstance(value, float):
        if not math.isfinite(value) or value != int(value):
            raise OmppInputError(f"config field {full!r}: expected an integer, found "
                                 f"{value!r}")
        value = int(value)
    if isinstance(value, list):
        value = tuple(value)
    return value
