"""Monotonic piecewise-linear 1-D maps with linear tails (CaDeX++ appendix A), as pure functions.

A map is given per point by B sorted knots ``alpha`` (inputs), ``beta`` (outputs) and two
positive outer slopes. Between knots it interpolates linearly; outside it extends with the
outer slopes. Every piece has a positive slope, so the map is strictly increasing and its
inverse is the same kind of map with the roles of ``alpha`` and ``beta`` swapped.
"""

from __future__ import annotations

import torch
from torch import Tensor


def knots_from_increments(raw: Tensor, n_control: int, min_increment: float,
                          max_slope: float) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Turn network outputs in (0, 1) into knots and outer slopes.

    raw: (N, 2 * B + 2), laid out as B alpha increments, B beta increments, then the left and
    right slope; the first B/2 increments of each build the knots left of 0 (cumulated
    outwards), the last B/2 those right of 0.
    Returns alpha (N, B) and beta (N, B), both strictly increasing, k_left (N,), k_right (N,).
    """
    b = n_control
    if b < 2 or b % 2:
        raise ValueError(f"n_control must be even and >= 2, got {b}")
    if raw.shape[-1] != 2 * b + 2:
        raise ValueError(f"expected raw of width {2 * b + 2}, got {tuple(raw.shape)}")
    half = b // 2
    inc = raw[:, : 2 * b] + min_increment

    def sorted_knots(d: Tensor) -> Tensor:
        neg = -torch.cumsum(d[:, :half], dim=1).flip(1)
        pos = torch.cumsum(d[:, half:], dim=1)
        return torch.cat([neg, pos], dim=1)

    alpha = sorted_knots(inc[:, :b])
    beta = sorted_knots(inc[:, b:])
    k_left = max_slope * raw[:, 2 * b] + min_increment
    k_right = max_slope * raw[:, 2 * b + 1] + min_increment
    return alpha, beta, k_left, k_right


def piecewise_linear(z: Tensor, alpha: Tensor, beta: Tensor, k_left: Tensor,
                     k_right: Tensor) -> Tensor:
    """Evaluate the map. z: (N,); alpha, beta: (N, B) increasing; k_left, k_right: (N,) > 0."""
    b = alpha.shape[1]
    idx = (z.unsqueeze(1) >= alpha).sum(dim=1)  # (N,) piece index in 0..B
    lo = (idx - 1).clamp(0, b - 2)
    hi = lo + 1
    a0 = alpha.gather(1, lo[:, None])[:, 0]
    a1 = alpha.gather(1, hi[:, None])[:, 0]
    b0 = beta.gather(1, lo[:, None])[:, 0]
    b1 = beta.gather(1, hi[:, None])[:, 0]
    inner = (z - a0) * (b1 - b0) / (a1 - a0) + b0
    left = k_left * (z - alpha[:, 0]) + beta[:, 0]
    right = k_right * (z - alpha[:, -1]) + beta[:, -1]
    return torch.where(idx == 0, left, torch.where(idx == b, right, inner))


def piecewise_linear_inverse(y: Tensor, alpha: Tensor, beta: Tensor, k_left: Tensor,
                             k_right: Tensor) -> Tensor:
    """Exact inverse of ``piecewise_linear`` with the same parameters."""
    return piecewise_linear(y, beta, alpha, 1.0 / k_left, 1.0 / k_right)
