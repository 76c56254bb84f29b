"""The training objective's terms and weights: ``LossConfig``."""

from __future__ import annotations

from dataclasses import dataclass

from data_prep.ranges import (COUNT_MAX, PIXELS_MAX, WEIGHT_MAX, above, at_least,
                              check_fields)
from ompp.common.errors import OmppInputError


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
    """Deprecated (removed in 0.3.0): above 0, the fit runs
    ``ompp.fit.strategies.HardExampleWeights(hard_weight_max)``, each correspondence
    weighted by its error over the batch's median, clipped to [1 / max, max]. 0: plain L1
    (the paper). Rejected: docs/rejected-options.md."""
    flow_outlier_factor: float = 0.0
    """Deprecated (removed in 0.3.0): above 0, the fit runs
    ``ompp.fit.strategies.FarFlowOutliers(flow_outlier_factor, flow_outlier_min_gap,
    longterm_outlier_step)``: flow correspondences that far apart whose error exceeds this x
    the batch's median flow error are dropped. 0: off, in every preset (it lost 4.3 AJ on
    the ten clips: docs/rejected-options.md)."""
    flow_outlier_min_gap: int = 2
    """Deprecated with ``flow_outlier_factor``: the smallest gap it may drop."""
