"""The paper's loss terms as pure per-correspondence functions, and their weighting."""

from __future__ import annotations

import torch
from torch import Tensor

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


def inlier_mask(err: Tensor, longterm: Tensor, step: int, cfg: LossConfig) -> Tensor:
    """After ``longterm_outlier_step``, drop long-term matches whose pixel error exceeds
    ``longterm_outlier_factor`` x the median error of the batch's long-term matches."""
    keep = torch.ones_like(longterm)
    if step < cfg.longterm_outlier_step or not bool(longterm.any()):
        return keep
    med = err[longterm].detach().median()
    return keep & ~(longterm & (err.detach() > cfg.longterm_outlier_factor * med))


def weighted_mean(values: Tensor, weights: Tensor) -> Tensor:
    s = weights.sum()
    return (values * weights).sum() / s.clamp(min=1e-12)


def hard_weights(err: Tensor, max_weight: float) -> Tensor:
    """Per-correspondence weights err / median(err), clipped to [1/max, max], no gradient.

    With L1 every point pulls with the same force, so a small region that moves unlike the
    rest is outvoted; weighting by the relative error turns the loss towards L2 for the worst
    points while the clip keeps single outliers from taking over."""
    if max_weight <= 0:
        return torch.ones_like(err)
    e = err.detach()
    return (e / e.median().clamp(min=1e-6)).clamp(1.0 / max_weight, max_weight)
