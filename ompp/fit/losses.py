"""The paper's loss terms as pure per-correspondence functions, and their weighting."""

from __future__ import annotations

import torch
from torch import Tensor

from ompp.common.camera import Pinhole, project, unproject
from ompp.common.device import constant
from ompp.common.pixels import CENTRES, in_frame
from ompp.config import LossConfig


def pixel_l1(pred: Tensor, target: Tensor) -> Tensor:
    """L_p per correspondence: |pred - target|_1 over (x, y). (N, 2), (N, 2) -> (N,)."""
    return (pred - target).abs().sum(dim=1)


def depth_consistency(z_mapped: Tensor, depth_target: Tensor) -> Tensor:
    """L_d: |z of the mapped point - optimised depth at the target pixel|. (N,) -> (N,)."""
    return (z_mapped - depth_target).abs()


def depth_prior_l1(depth: Tensor, prior: Tensor) -> Tensor:
    """Value part of L_reg: |D - D_init|. (N,) -> (N,)."""
    return (depth - prior).abs()


def depth_gradient_l2(grad: Tensor, grad_prior: Tensor) -> Tensor:
    """Gradient part of L_reg: |grad D - grad D_init|_2. (N, 2) -> (N,)."""
    return (grad - grad_prior).norm(dim=1)


def longterm_weight(step: int, cfg: LossConfig) -> float:
    """Weight of the long-term term at ``step`` from the piecewise-constant schedule."""
    w = cfg.longterm_schedule[0][1]
    for start, value in cfg.longterm_schedule:
        if step >= start:
            w = value
    return w


def masked_median(values: Tensor, mask: Tensor) -> Tensor:
    """0-d: the lower median of ``values`` (N,) where ``mask`` (N,) bool holds, as
    ``values[mask].median()`` gives it, without reading the mask's count on the host
    (+inf where the mask holds nowhere)."""
    ranked = torch.sort(torch.where(mask, values, torch.inf)).values
    k = mask.sum()
    return ranked.gather(0, ((k - 1) // 2).clamp(min=0).view(1))[0]


def inlier_mask(err: Tensor, longterm: Tensor, step: int, cfg: LossConfig) -> Tensor:
    """After ``longterm_outlier_step``, drop long-term matches whose pixel error exceeds
    ``longterm_outlier_factor`` x the median error of the batch's long-term matches."""
    keep = torch.ones_like(longterm)
    if step < cfg.longterm_outlier_step:
        return keep
    med = masked_median(err.detach(), longterm)
    return keep & ~(longterm & (err.detach() > cfg.longterm_outlier_factor * med))


def weighted_mean(values: Tensor, weights: Tensor) -> Tensor:
    s = weights.sum()
    return (values * weights).sum() / s.clamp(min=1e-12)


def outside_frame(xy: Tensor, width: int, height: int, padding: float) -> Tensor:
    """(N,) bool: pixel (x, y) lies more than ``padding`` px outside [0, W-1] x [0, H-1]
    (the release's ``get_in_range_mask``, negated: its padding is counted from the pixel
    centres, ``ompp.common.pixels``)."""
    return ~in_frame(xy, width, height, CENTRES + padding)


def project_for_loss(points: Tensor, cam: Pinhole, cfg: LossConfig
                     ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Project (N, 3) camera-space predictions for the loss. Returns pixels (N, 2) (x, y),
    depth z (N,), ``valid`` (N,) bool (the pixel term may use it) and ``z_ok`` (N,) bool
    (|z| >= ``cfg.min_depth``: the depth term may use it).

    With ``cfg.mask_invalid`` a point at or behind the camera plane is projected at depth 1
    instead (its pixel is never used, and no 1 / z reaches the gradient) and a pixel more
    than ``cfg.mask_padding_px`` off the frame is not valid; without it every point is
    valid and z is clamped at 1e-6, as before (one point behind the camera then gives a
    pixel error of ~1e8)."""
    if not cfg.mask_invalid:
        xy, z = project(points, cam)
        ones = torch.ones_like(z, dtype=torch.bool)
        return xy, z, ones, ones
    z = points[:, 2]
    z_ok = z.abs() >= cfg.min_depth
    safe = torch.where(z_ok[:, None], points, constant((0.0, 0.0, 1.0), points))
    xy, _ = project(safe, cam)
    valid = z_ok & ~outside_frame(xy, cam.width, cam.height, cfg.mask_padding_px)
    return xy, z, valid, z_ok


def split_mean(values: Tensor, weights: Tensor, longterm: Tensor, w_long: float,
               separate: bool, supervision: tuple[Tensor | None, float] | None = None
               ) -> Tensor:
    """The weighted mean of the flow correspondences plus ``w_long`` x that of the long-term
    ones (``separate``, the release: each part has a fixed share whatever its count), or
    one weighted mean over both with long-term weights scaled by ``w_long``. (N,) values,
    (N,) weights, (N,) bool longterm -> scalar. ``supervision`` (``supervised``, ``w_sup``):
    (N,) bool marking pairs of external tracks, a third part of weight ``w_sup`` treated
    the same way."""
    supervised, w_sup = supervision if supervision is not None else (None, 0.0)
    if supervised is None or not bool(supervised.any()):
        if not separate:
            return weighted_mean(values, weights * torch.where(longterm, w_long, 1.0))
        long = longterm.to(values.dtype)
        out = weighted_mean(values, weights * (1.0 - long))
        if bool(longterm.any()):
            out = out + w_long * weighted_mean(values, weights * long)
        return out
    if not separate:
        scale = torch.where(supervised, w_sup, torch.where(longterm, w_long, 1.0))
        return weighted_mean(values, weights * scale)
    sup = supervised.to(values.dtype)
    rest = split_mean(values, weights * (1.0 - sup), longterm & ~supervised, w_long, True)
    return rest + w_sup * weighted_mean(values, weights * sup)


def outlier_l1(points: Tensor, xy_target: Tensor, depth_target: Tensor, cam: Pinhole) -> Tensor:
    """Bounded pull-back for predictions that cannot be projected usefully (behind the
    camera, at its plane, or far off the frame): |P - lift(target)|_1 x f / d_target.

    points: (N, 3) predicted camera-space points; xy_target: (N, 2) target pixels (x, y);
    depth_target: (N,) > 0 depth lifting the target (no gradient wanted). Returns (N,).
    Near the target this is about the pixel error; unlike it, it is linear in the point,
    so its gradient is at most f / d_target whatever the point's own depth."""
    target = unproject(xy_target, depth_target, cam)
    return (points - target).abs().sum(dim=1) * (cam.focal / depth_target)


def hard_weights(err: Tensor, max_weight: float, valid: Tensor | None = None) -> Tensor:
    """Per-correspondence weights err / median(err), clipped to [1/max, max], no gradient.

    With L1 every point pulls with the same force, so a small region that moves unlike the
    rest is outvoted; weighting by the relative error turns the loss towards L2 for the worst
    points while the clip keeps single outliers from taking over."""
    if max_weight <= 0:
        return torch.ones_like(err)
    e = err.detach()
    med = (e[valid] if valid is not None and bool(valid.any()) else e).median()
    return (e / med.clamp(min=1e-6)).clamp(1.0 / max_weight, max_weight)
