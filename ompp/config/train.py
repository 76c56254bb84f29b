"""How a fit runs: ``TrainConfig`` (batches, learning rates, schedules, checkpoints) and
the fields that steer a run without changing what it computes."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from data_prep.ranges import (COUNT_MAX, PIXELS_MAX, WEIGHT_MAX, above, at_least,
                              check_fields, fraction)
from ompp.common.errors import OmppInputError


@dataclass(frozen=True)
class TrainConfig:
    """Test-time optimisation."""

    SECTION = "train"
    RANGES = dict(
        iterations=at_least(1, COUNT_MAX), budget_frames=at_least(0, 100_000),
        budget_power=at_least(0.0, 2.0), budget_short_power=at_least(0.0, 2.0),
        budget_min_iterations=at_least(1, COUNT_MAX),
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
        diverge_max_returns=at_least(0, 1000), residual_sampling=fraction(),
        residual_cell_px=above(0.0, PIXELS_MAX), residual_keep=fraction(),
        coarse_start=fraction())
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
    """0: ``iterations`` steps whatever the video's length. N > 0: ``iterations`` steps for
    a video of N frames, and for one of T frames ``iterations * (T / N) ** p`` (at least
    ``budget_min_iterations``), p ``budget_power`` for a longer video and
    ``budget_short_power`` for a shorter one, every step schedule scaled alike
    (``for_frames``)."""
    budget_power: float = 1.0
    """How the steps grow with a video longer than ``budget_frames``: 1, in proportion to
    its length (each frame the steps per frame of a ``budget_frames`` clip); below 1, fewer
    steps per frame as it grows (the network and its spatial grids are shared by every
    frame)."""
    budget_short_power: float = 0.0
    """How the steps shrink with a video shorter than ``budget_frames``: 0, not at all (the
    whole budget); 1, in proportion to its length."""
    budget_min_iterations: int = 1
    """The fewest steps ``budget_short_power`` leaves a short video."""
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
    residual_sampling: float = 0.0
    """0: a pair's points are drawn in proportion to the pools' weights alone. a > 0: each
    candidate's weight is also multiplied by ``(1 - a) + a * R / mean(R)``, R the fit's
    running pixel error in the candidate's frame and cell (``ompp.fit.residual_map``), so
    that a fast object the fit still misses is drawn more often than its share of the
    pixels once the background is fitted. What is drawn changes, not the loss's weights."""
    residual_cell_px: float = 32.0
    """Side of the cells of that running error, pixels at ``REFERENCE_HEIGHT`` rows."""
    residual_keep: float = 0.9
    """Each batch moves a cell's running error by (1 - this) towards the batch's mean
    error there."""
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
    """Deprecated (removed in 0.3.0): above 0, the fit runs
    ``ompp.fit.strategies.ClipDeformGradient(deform_grad_clip)``, the gradient norm of the
    deformation network and its grids clipped (0: none, as in the release;
    docs/rejected-options.md). Its gradient norm differs by 60x between clips (median 1.4
    on breakdance, 82 on libby at the cpu preset), so one threshold clips some clips often
    and others never."""
    pair_sigma: float = 10.0
    """Flow partner frames are drawn with Gaussian weights of this sigma (frames)."""
    pair_flat_gaps: int = 4
    """Gaps 1..pair_flat_gaps are equally likely (release 4)."""
    pair_max_gap: int = 12
    """Largest gap of a flow pair used for fitting."""
    pair_weight_span: float = 12.0
    """Pair weight is ``cos((gap - 1) / pair_weight_span * pi / 3)``."""
    coarse_start: float = 0.0
    """A coarse-to-fine start: during the first this fraction of the steps the finest
    temporal grid and every block's finest spatial grid get no update, so they keep their
    near-zero start and the coarser grids and the networks fit the motion first. 0: every
    grid from the first step (the release). Measured on the long videos: issue 42's note."""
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
