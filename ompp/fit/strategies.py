"""Fit strategies: changes to the fit that were measured and rejected as defaults, kept as
objects a caller passes (``RunOptions(strategies=...)``, ``ompp.track(strategies=...)``)
instead of branches of the central step, as gsplat keeps its densification strategies.

A strategy may reweight the batch's correspondences (``reweight``) and edit the gradients
after the backward pass (``edit_gradients``); the objective and the step call every
strategy given, in order, and name none. Their measurements: docs/rejected-options.md.

The config fields that turned them on (``loss.hard_weight_max``,
``loss.flow_outlier_factor``, ``train.deform_grad_clip``) still work: ``from_config``
turns a non-zero one into its strategy with a DeprecationWarning; release
``ompp.common.options.REMOVED_IN`` removes them (CHANGELOG.md)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import torch
from torch import Tensor

from ompp.common.errors import OmppInputError
from ompp.common.options import REMOVED_IN
from ompp.fit.losses import hard_weights, masked_median


class FitStrategy:
    """What a strategy may change; the base changes nothing. Subclasses are frozen
    dataclasses, so that their ``repr`` names all they do (it enters the fit's
    fingerprint: a checkpoint made with other strategies is not resumed)."""

    def reweight(self, err: Tensor, batch, valid: Tensor, step: int, weights: Tensor
                 ) -> Tensor:
        """(N,) weights of the batch's correspondences -> (N,) weights. ``err`` (N,) is
        each correspondence's pixel error (0 where the prediction is not ``valid``),
        ``batch`` an ``ompp.fit.sampler.Batch``. No gradient may flow through the
        weights."""
        return weights

    def edit_gradients(self, model, step: int) -> None:
        """Change the gradients of ``model`` after the backward pass, before the update
        (after the gradient norms the step records were computed)."""


@dataclass(frozen=True)
class HardExampleWeights(FitStrategy):
    """Each correspondence weighted by its own error over the batch's median error,
    clipped to [1 / ``max_weight``, ``max_weight``]: a minority motion pulls as hard as the
    dominant one. Rejected: parkour 19.71 -> 18.03 AJ, bmx-trees 25.20 -> 20.00 at 2,400
    steps with 4."""

    max_weight: float = 4.0

    def __post_init__(self):
        if not self.max_weight > 0:
            raise OmppInputError(f"HardExampleWeights.max_weight: expected a number above 0, "
                                 f"found {self.max_weight}")

    def reweight(self, err, batch, valid, step, weights):
        return weights * hard_weights(err, self.max_weight, valid)


@dataclass(frozen=True)
class FarFlowOutliers(FitStrategy):
    """From step ``start_step`` on, drop flow correspondences at least ``min_gap`` frames
    apart whose error exceeds ``factor`` x the median error of the batch's flow
    correspondences, as the release drops long-term matches. Rejected: the ten clips'
    AJ 51.12 -> 46.82 at 600 steps with 2."""

    factor: float = 2.0
    min_gap: int = 2
    start_step: int = 0

    def __post_init__(self):
        if not self.factor > 0 or self.min_gap < 1 or self.start_step < 0:
            raise OmppInputError(f"FarFlowOutliers: expected factor > 0, min_gap >= 1 and "
                                 f"start_step >= 0, found {self}")

    def reweight(self, err, batch, valid, step, weights):
        if step < self.start_step:
            return weights
        flow = batch.flow & valid
        e = err.detach()
        far = flow & ((batch.t_dst - batch.t_src).abs() >= self.min_gap)
        return weights * (~(far & (e > self.factor * masked_median(e, flow)))).float()


@dataclass(frozen=True)
class ClipDeformGradient(FitStrategy):
    """Clip the gradient norm of the deformation network and its grids to ``max_norm``.
    Rejected: that norm differs by 60x between clips (median 1.4 on breakdance, 82 on
    libby at the ``cpu`` preset), so one threshold clips some clips often, others never."""

    max_norm: float = 10.0

    def __post_init__(self):
        if not self.max_norm > 0:
            raise OmppInputError(f"ClipDeformGradient.max_norm: expected a number above 0, "
                                 f"found {self.max_norm}")

    def edit_gradients(self, model, step):
        torch.nn.utils.clip_grad_norm_(list(model.deform.parameters()), self.max_norm)


def from_config(cfg) -> tuple[FitStrategy, ...]:
    """The strategies that ``cfg``'s deprecated fields turn on (none at their default 0),
    each with a DeprecationWarning; ``cfg`` is the fit's config, its steps already scaled
    to the video (``longterm_outlier_step`` is where ``FarFlowOutliers`` starts)."""
    lc, tc = cfg.loss, cfg.train
    turned_on = [(field, strategy) for field, value, strategy in (
        ("loss.flow_outlier_factor", lc.flow_outlier_factor,
         lambda: FarFlowOutliers(lc.flow_outlier_factor, lc.flow_outlier_min_gap,
                                 lc.longterm_outlier_step)),
        ("loss.hard_weight_max", lc.hard_weight_max,
         lambda: HardExampleWeights(lc.hard_weight_max)),
        ("train.deform_grad_clip", tc.deform_grad_clip,
         lambda: ClipDeformGradient(tc.deform_grad_clip))) if value > 0]
    out = []
    for field, make in turned_on:
        strategy = make()
        warnings.warn(f"config field '{field}' is deprecated and is removed in {REMOVED_IN}: "
                      f"pass ompp.fit.strategies.{strategy!r} in RunOptions(strategies=...) "
                      "or ompp.track(strategies=...)", DeprecationWarning, stacklevel=3)
        out.append(strategy)
    return tuple(out)


def fingerprint(strategies: tuple[FitStrategy, ...]) -> str:
    """What the strategies add to a fit's fingerprint ('' for none)."""
    return ":strategies-" + ";".join(map(repr, strategies)) if strategies else ""
