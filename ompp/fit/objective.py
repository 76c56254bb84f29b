"""The objective of one batch: the loss terms of the paper's eq. 6-9 (and the release's
outlier and depth-gradient terms) combined with their weights, from the model's predictions
(``TrackerModel.predict``, whatever its backend)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import torch

from ompp.config import LossConfig
from ompp.fit.losses import (depth_consistency, depth_gradient_l2, depth_prior_l1, inlier_mask,
                             longterm_weight, outlier_l1, pixel_l1, project_for_loss,
                             split_mean, weighted_mean)
from ompp.fit.sampler import Batch
from ompp.fit.strategies import FitStrategy
from ompp.model.tracker import TrackerModel


@dataclass(frozen=True)
class LossTerms:
    """The loss of one batch, each a 0-d tensor: ``total`` (what is minimised, with
    gradients), ``pixel`` (eq. 7, flow and long-term correspondences averaged apart),
    ``pixel_flow`` / ``pixel_longterm`` / ``pixel_supervised`` (the mean pixel error of
    each kind, detached, for the log), the depth terms ``depth`` (eq. 8), ``depth_prior``
    and ``depth_grad`` (when depth is used), and ``outlier`` with ``n_masked`` (the bounded
    term of predictions behind the camera or off the frame). A term the batch does not
    have is None."""

    total: torch.Tensor
    pixel: torch.Tensor
    pixel_flow: torch.Tensor
    pixel_longterm: torch.Tensor | None = None
    pixel_supervised: torch.Tensor | None = None
    depth: torch.Tensor | None = None
    depth_prior: torch.Tensor | None = None
    depth_grad: torch.Tensor | None = None
    outlier: torch.Tensor | None = None
    n_masked: torch.Tensor | None = None
    point_error: torch.Tensor | None = field(default=None, compare=False)
    """(N,) detached pixel error of every correspondence of the batch (0 where the
    prediction is invalid): what ``ompp.fit.residual_map`` follows. Not a term."""

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "point_error":
                continue
            if v is None and f.name in ("total", "pixel", "pixel_flow"):
                raise ValueError(f"LossTerms.{f.name}: expected a 0-d tensor, found None")
            if v is not None and (not isinstance(v, torch.Tensor) or v.ndim != 0):
                raise ValueError(f"LossTerms.{f.name}: expected a 0-d tensor, found "
                                 f"{type(v).__name__} of shape {getattr(v, 'shape', '?')}")

    def present(self) -> list[str]:
        """The names of the terms there are, ``total`` last: the keys of ``as_floats``."""
        return [f.name for f in fields(self) if f.name not in ("total", "point_error")
                and getattr(self, f.name) is not None] + ["total"]

    def as_floats(self) -> dict[str, float]:
        """The terms there are, as floats by name (``total`` last), as a step records them
        (one host read per term; ``ompp.fit.step.read_numbers`` reads them at once)."""
        return {n: float(getattr(self, n).detach()) for n in self.present()}


def loss_terms(model: TrackerModel, batch: Batch, lc: LossConfig, step: int,
               strategies: tuple[FitStrategy, ...] = ()) -> LossTerms:
    """Every loss term of one batch and their weighted ``total``; pure in the model's
    parameters. Each of ``strategies`` (``ompp.fit.strategies``) reweights the
    correspondences of the pixel term in turn.

    Flow and long-term correspondences are averaged apart and then weighted
    (``LossConfig.separate_means``); predictions behind or at the camera plane or off the
    frame leave the pixel and depth terms for the bounded ``outlier`` term
    (``LossConfig.mask_invalid``)."""
    use_depth = bool(lc.w_depth or lc.w_depth_prior or lc.w_depth_grad)
    points, depth = model.predict(batch.t_src, batch.xy_src, batch.t_dst, batch.xy_dst,
                                  use_depth)
    cam = model.cam
    xy_pred, z_pred, valid, z_ok = project_for_loss(points, cam, lc)
    err = torch.where(valid, pixel_l1(xy_pred, batch.xy_dst), 0.0)
    keep = inlier_mask(err, batch.longterm & valid, step, lc) & valid
    w_long = longterm_weight(step, lc)
    weights = batch.weight * keep.float()
    for strategy in strategies:
        weights = strategy.reweight(err, batch, valid, step, weights)

    def combine(values: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        return split_mean(values, w, batch.longterm, w_long, lc.separate_means,
                          (batch.supervised, lc.w_supervise))

    terms = {"pixel": combine(err, weights)}
    terms["pixel_flow"] = weighted_mean(err, weights * batch.flow.float()).detach()
    _, n_longterm, n_supervised = batch.kind_counts()
    if n_longterm:
        terms["pixel_longterm"] = weighted_mean(err, weights * batch.longterm.float()).detach()
    if n_supervised:
        terms["pixel_supervised"] = weighted_mean(err, weights * batch.supervised.float()
                                                  ).detach()
    total = lc.w_pixel * terms["pixel"]
    d_dst = None
    if depth is not None:
        d_dst, d_prior, grad, grad_prior = depth
        # an occluded point's target pixel shows the occluder: its depth says nothing of it
        w_all = batch.weight * torch.where(batch.longterm, keep, True).float()
        terms["depth"] = combine(torch.where(z_ok, depth_consistency(z_pred, d_dst), 0.0),
                                 w_all * (batch.depth_ok & z_ok).float())
        terms["depth_prior"] = combine(depth_prior_l1(d_dst, d_prior), w_all)
        terms["depth_grad"] = combine(depth_gradient_l2(grad, grad_prior), w_all)
        total = (total + lc.w_depth * terms["depth"] + lc.w_depth_prior * terms["depth_prior"]
                 + lc.w_depth_grad * terms["depth_grad"])
    if lc.mask_invalid and lc.w_outlier:
        if d_dst is None:
            with torch.no_grad():
                d_dst = model.depth.sample(batch.t_dst, batch.xy_dst)
        out_w = batch.weight * (~valid).float()
        terms["outlier"] = (outlier_l1(points, batch.xy_dst, d_dst.detach(), cam) * out_w
                            ).sum() / batch.weight.sum().clamp(min=1e-12)
        terms["n_masked"] = (~valid).sum().float().detach()
        total = total + lc.w_outlier * terms["outlier"]
    return LossTerms(total=total, point_error=err.detach(), **terms)

