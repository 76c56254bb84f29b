"""Hand-fused operations of the fast deformation path, with closed-form backward passes.

The reference path (``ompp.model.grids``, ``ompp.model.piecewise``) builds each block from dozens of
small autograd operations; their saved intermediates, zero-filled gradients of column
selections and ``grid_sample``'s serial backward took most of a training step. Here each
piece is one ``torch.autograd.Function`` that saves only its inputs and recomputes the rest:

- ``grid_rows``: the first MLP layer's output from the spatial grids, the temporal code and
  the two conditioning coordinates, as one weighted gather of 4 bilinear corners per grid
  level, one row per frame and two rows scaled by the coordinates, from a table of
  projected rows (see ``CadexCoupling.fused_table``); backward is one scatter that also
  yields the gradient of the coordinates.
- ``piecewise_linear_fused``: sigmoid, knots and the monotonic piecewise-linear map (or its
  inverse) of ``ompp.model.piecewise``, evaluated exactly as there, with the gradient written out.
- ``coupling_block``: the whole block (grid rows, both small layers, the map) in one compiled
  pass each way, on a CPU with numba only and only when the backend says so
  (``DeformConfig.block_kernel``): measured slower than the pieces above here.

Both compute the same functions as the reference, up to floating-point rounding. With
``compiled=True`` (the caller's backend decides: ``ompp.model.backend.Backend.serves``) they
run the compiled loops of ``ompp.model.fast.kernels``; otherwise the torch operations below,
which the tests hold equal to them.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from ompp.common.device import constant
from ompp.model.fast import kernels
from ompp.model.piecewise import knots_from_increments


def bilinear_corners(u: Tensor, v: Tensor, side: int, offset: int
                     ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Corner rows and weights of a bilinear lookup in a ``side`` x ``side`` grid stored
    row-major from row ``offset`` of a table, at (N,) coordinates u (column) and v (row) in
    [-1, 1], corner-aligned with border clamping (``grid_sample`` with
    ``align_corners=True, padding_mode="border"``).

    Returns idx (N, 4) long, the rows of corners (v0, u0), (v0, u1), (v1, u0), (v1, u1);
    w (N, 4) their weights; fu, fv (N,) the fractional positions inside the cell.
    """
    s = side - 1
    pu = ((u + 1) * (0.5 * s)).clamp(0, s)
    pv = ((v + 1) * (0.5 * s)).clamp(0, s)
    u0 = pu.floor().clamp(max=max(s - 1, 0))
    v0 = pv.floor().clamp(max=max(s - 1, 0))
    fu, fv = pu - u0, pv - v0
    base = offset + v0.long() * side + u0.long()
    idx = torch.stack([base, base + 1, base + side, base + side + 1], 1)
    w = torch.stack([(1 - fu) * (1 - fv), fu * (1 - fv), (1 - fu) * fv, fu * fv], 1)
    return idx, w, fu, fv


def _scatter_rows_and_dots(table: Tensor, idx: Tensor, w: Tensor, g: Tensor
                           ) -> tuple[Tensor, Tensor]:
    """Backward of ``out[n] = sum_k w[n, k] table[idx[n, k]]`` with torch operations:
    grad_table (R, D) and dots (N, K) = table[idx[n, k]] . g[n], the gradient of w."""
    grad = torch.zeros_like(table)
    dots = torch.empty(idx.shape, dtype=table.dtype, device=table.device)
    for j in range(idx.shape[1]):   # one column at a time: no (N, K, D) temporary
        grad.index_add_(0, idx[:, j], g * w[:, j:j + 1])
        dots[:, j] = (table.index_select(0, idx[:, j]) * g).sum(1)
    return grad, dots


def _rows_and_weights(u: Tensor, v: Tensor, extra: Tensor, levels, linear):
    idx, w, fus, fvs = [], [], [], []
    for side, offset in levels:
        i, wt, fu, fv = bilinear_corners(u, v, side, offset)
        idx.append(i)
        w.append(wt)
        fus.append(fu)
        fvs.append(fv)
    idx.append(extra[:, None])
    w.append(torch.ones_like(u)[:, None])
    if linear is not None:
        idx.append(constant(linear, u, torch.int64).expand(len(u), 2))
        w.append(torch.stack([u, v], 1))
    return torch.cat(idx, 1), torch.cat(w, 1), fus, fvs


class _GridRows(torch.autograd.Function):
    @staticmethod
    def forward(ctx, table, u, v, extra, levels, linear, slope, compiled):
        ctx.levels, ctx.linear, ctx.slope, ctx.compiled = levels, linear, slope, compiled
        if compiled:
            out = kernels.grid_forward(table, u, v, extra, levels, linear, slope)
        else:
            idx, w, _, _ = _rows_and_weights(u, v, extra, levels, linear)
            out = F.embedding_bag(idx, table, per_sample_weights=w, mode="sum")
            if slope is not None:
                out = F.leaky_relu(out, slope)
        ctx.save_for_backward(table, u, v, extra, out)
        return out

    @staticmethod
    def backward(ctx, g):
        table, u, v, extra, out = ctx.saved_tensors
        none = (None,) * 5
        if ctx.compiled:
            grad_table, grad_u, grad_v = kernels.grid_backward(
                table, u, v, extra, ctx.levels, ctx.linear, ctx.slope, out, g)
            return grad_table, grad_u, grad_v, *none
        if ctx.slope is not None:
            g = g * torch.where(out > 0, 1.0, ctx.slope)
        idx, w, fus, fvs = _rows_and_weights(u, v, extra, ctx.levels, ctx.linear)
        grad_table, dots = _scatter_rows_and_dots(table, idx, w, g.contiguous())
        grad_u = torch.zeros_like(u)
        grad_v = torch.zeros_like(v)
        # the clamped border passes no gradient, as in grid_sample
        inside_u = ((u > -1) & (u < 1)).to(u.dtype)
        inside_v = ((v > -1) & (v < 1)).to(v.dtype)
        for k, (side, _) in enumerate(ctx.levels):
            d0, d1, d2, d3 = dots[:, 4 * k: 4 * k + 4].unbind(1)
            fu, fv = fus[k], fvs[k]
            half = 0.5 * (side - 1)
            grad_u += ((1 - fv) * (d1 - d0) + fv * (d3 - d2)) * (half * inside_u)
            grad_v += ((1 - fu) * (d2 - d0) + fu * (d3 - d1)) * (half * inside_v)
        if ctx.linear is not None:
            grad_u += dots[:, -2]
            grad_v += dots[:, -1]
        return grad_table, grad_u, grad_v, *none


def grid_rows(table: Tensor, u: Tensor, v: Tensor, extra: Tensor,
              levels: tuple[tuple[int, int], ...], linear: tuple[int, int] | None = None,
              slope: float | None = None, compiled: bool = False) -> Tensor:
    """Sum of bilinear lookups of grids stored in ``table``, one plain row per point and,
    with ``linear``, u and v times two fixed rows:
    ``out[n] = sum_levels bilinear(u[n], v[n]) + table[extra[n]]
    + u[n] table[linear[0]] + v[n] table[linear[1]]``, then, with ``slope``, a leaky ReLU
    of that negative slope (>= 0).

    table: (R, D); u, v: (N,) coordinates in [-1, 1] (u along a grid's columns, v along its
    rows); extra: (N,) long rows; levels: (side, first row) of each grid, stored row-major.
    Returns (N, D). Gradients reach table, u and v. ``compiled``: the compiled kernels of
    ``ompp.model.fast.kernels`` (float32 CPU tensors, numba installed), else torch operations.
    """
    if slope is not None and slope < 0:
        raise ValueError(f"slope: expected a negative slope >= 0, got {slope}")
    return _GridRows.apply(table, u, v, extra, levels, linear, slope, compiled)


def _knot_grad(g: Tensor) -> Tensor:
    """Gradient of the increments of ``knots_from_increments``' sorted knots: (N, B) -> (N, B).

    Knots left of 0 are minus the cumulated increments taken outwards, those right of it the
    cumulated increments: each increment moves every knot further out on its side."""
    half = g.shape[1] // 2
    neg = -torch.cumsum(g[:, :half], 1).flip(1)
    pos = torch.cumsum(g[:, half:].flip(1), 1).flip(1)
    return torch.cat([neg, pos], 1)


class _PiecewiseLinear(torch.autograd.Function):
    @staticmethod
    def _pieces(z, logits, n_control, min_increment, max_slope, inverse):
        r = torch.sigmoid(logits)
        alpha, beta, kl, kr = knots_from_increments(r, n_control, min_increment, max_slope)
        if inverse:
            a, b, sl, sr = beta, alpha, 1.0 / kl, 1.0 / kr
        else:
            a, b, sl, sr = alpha, beta, kl, kr
        idx = (z.unsqueeze(1) >= a).sum(dim=1)
        lo = (idx - 1).clamp(0, n_control - 2)[:, None]
        hi = lo + 1
        return r, kl, kr, a, b, sl, sr, idx, lo, hi

    @staticmethod
    def forward(ctx, z, logits, n_control, min_increment, max_slope, inverse, compiled):
        ctx.args = (n_control, min_increment, max_slope, inverse)
        ctx.compiled = compiled
        ctx.save_for_backward(z, logits)
        if compiled:
            return kernels.pwl_forward(z, logits, *ctx.args)
        _, _, _, a, b, sl, sr, idx, lo, hi = _PiecewiseLinear._pieces(
            z, logits, n_control, min_increment, max_slope, inverse)
        a0, a1 = a.gather(1, lo)[:, 0], a.gather(1, hi)[:, 0]
        b0, b1 = b.gather(1, lo)[:, 0], b.gather(1, hi)[:, 0]
        inner = (z - a0) * (b1 - b0) / (a1 - a0) + b0
        left = sl * (z - a[:, 0]) + b[:, 0]
        right = sr * (z - a[:, -1]) + b[:, -1]
        return torch.where(idx == 0, left, torch.where(idx == n_control, right, inner))

    @staticmethod
    def backward(ctx, g):
        z, logits = ctx.saved_tensors
        n_control, min_increment, max_slope, inverse = ctx.args
        if ctx.compiled:
            grad_z, grad_logits = kernels.pwl_backward(z, logits, g, *ctx.args)
            return grad_z, grad_logits, None, None, None, None, None
        r, kl, kr, a, b, sl, sr, idx, lo, hi = _PiecewiseLinear._pieces(
            z, logits, *ctx.args)
        a0, a1 = a.gather(1, lo)[:, 0], a.gather(1, hi)[:, 0]
        b0, b1 = b.gather(1, lo)[:, 0], b.gather(1, hi)[:, 0]
        left, right = idx == 0, idx == n_control
        inner = ~(left | right)
        span = a1 - a0
        s = (b1 - b0) / span
        t = (z - a0) / span
        zero = torch.zeros_like(z)
        grad_z = g * torch.where(left, sl, torch.where(right, sr, s))
        # each point's value depends on two knots (a0, a1), (b0, b1); a tail on one
        ga_lo = g * torch.where(inner, s * (t - 1), torch.where(left, -sl, zero))
        ga_hi = g * torch.where(inner, -s * t, torch.where(right, -sr, zero))
        gb_lo = g * torch.where(inner, 1 - t, left.to(z.dtype))
        gb_hi = g * torch.where(inner, t, right.to(z.dtype))
        grad_a = torch.zeros_like(a).scatter_add_(1, lo, ga_lo[:, None]).scatter_add_(
            1, hi, ga_hi[:, None])
        grad_b = torch.zeros_like(b).scatter_add_(1, lo, gb_lo[:, None]).scatter_add_(
            1, hi, gb_hi[:, None])
        grad_sl = g * torch.where(left, z - a[:, 0], zero)
        grad_sr = g * torch.where(right, z - a[:, -1], zero)
        if inverse:   # a, b were beta, alpha and the slopes 1 / k
            grad_alpha, grad_beta = grad_b, grad_a
            grad_kl, grad_kr = -grad_sl * sl * sl, -grad_sr * sr * sr
        else:
            grad_alpha, grad_beta = grad_a, grad_b
            grad_kl, grad_kr = grad_sl, grad_sr
        grad_r = torch.cat([_knot_grad(grad_alpha), _knot_grad(grad_beta),
                            (max_slope * grad_kl)[:, None], (max_slope * grad_kr)[:, None]], 1)
        return grad_z, grad_r * r * (1 - r), None, None, None, None, None


def piecewise_linear_fused(z: Tensor, logits: Tensor, n_control: int, min_increment: float,
                           max_slope: float, inverse: bool = False, compiled: bool = False
                           ) -> Tensor:
    """The map of ``ompp.model.piecewise`` (or its inverse) straight from network outputs.

    z: (N,) inputs; logits: (N, 2 B + 2) pre-sigmoid outputs laid out as for
    ``knots_from_increments``. Returns (N,); equal to
    ``piecewise_linear(z, *knots_from_increments(sigmoid(logits), ...))`` (or the inverse),
    with a backward pass that recomputes the knots instead of storing them. ``compiled``: as
    ``grid_rows``.
    """
    return _PiecewiseLinear.apply(z, logits, n_control, min_increment, max_slope, inverse,
                                  compiled)


class _CouplingBlock(torch.autograd.Function):
    @staticmethod
    def forward(ctx, table, u, v, extra, z, w2, b2, w3, b3, levels, linear, slope, pwl,
                inverse):
        ctx.args = (levels, linear, slope)
        ctx.pwl = (*pwl, inverse)
        y, kept = kernels.block_forward(table, u, v, extra, levels, linear, slope, w2, b2, w3,
                                        b3, z, *ctx.pwl)
        ctx.save_for_backward(table, u, v, extra, w2, w3, z, *kept)
        return y

    @staticmethod
    def backward(ctx, g):
        table, u, v, extra, w2, w3, z, *kept = ctx.saved_tensors
        g_table, g_u, g_v, g_z, g_w2, g_b2, g_w3, g_b3 = kernels.block_backward(
            table, u, v, extra, *ctx.args, w2, w3, z, g, *ctx.pwl, kept)
        return (g_table, g_u, g_v, None, g_z, g_w2, g_b2, g_w3, g_b3) + (None,) * 5


def coupling_block(table: Tensor, u: Tensor, v: Tensor, extra: Tensor, z: Tensor,
                   layers: tuple[Tensor, Tensor, Tensor, Tensor],
                   levels: tuple[tuple[int, int], ...], linear: tuple[int, int], slope: float,
                   pwl: tuple[int, float, float], inverse: bool = False) -> Tensor:
    """A whole CaDeX++ block of two hidden layers in one compiled pass each way:
    ``piecewise_linear_fused(z, mlp(leaky(grid_rows(table, u, v, extra, levels, linear))))``
    with ``mlp`` the hidden layer (leaky ReLU of negative slope ``slope``) and the output
    layer, ``layers`` = (w2 (H2, H1), b2 (H2,), w3 (K, H2), b3 (K,)) as ``nn.Linear`` keeps
    them, ``pwl`` = (n_control, min_increment, max_slope).

    z, u, v: (N,); extra: (N,) long. Returns (N,), equal to the per-operation path up to
    float32 rounding; gradients reach table, u, v, z and the four weights. Only where the
    backend has the block kernel (``Backend.block_kernel``) and serves ``table``: the caller
    keeps the per-operation path elsewhere.
    """
    return _CouplingBlock.apply(table, u, v, extra, z, *layers, levels, linear, slope, pwl,
                                inverse)
