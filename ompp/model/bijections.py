"""Invertible deformation between each frame's 3-D space and the shared canonical space.

``T_t`` (frame -> canonical) is a stack of coupling blocks; each block changes one coordinate
as a 1-D invertible function whose parameters depend only on the other two coordinates and the
frame index, so each block inverts exactly and analytically.

- ``CadexCoupling`` (the paper): latent code from the temporal grids and the block's own
  spatial grids, a tiny MLP, a monotonic piecewise-linear map (``ompp.model.piecewise``).
- ``AffineCoupling`` (OmniMotion-style, the "No CaDeX++" ablation): ``z' = k z + b`` from a
  global MLP of the conditioning coordinates and the temporal latent code.

Two implementations of the CaDeX++ stack compute the same function with the same parameters
(``DeformConfig.impl``): ``reference``, the direct transcription (concatenate the inputs of
the MLP, ``grid_sample`` the grids, autograd through every small operation), and ``fast``:

- the first MLP layer is linear, so its product with the bilinearly interpolated grid
  features equals the bilinear interpolation of the grid nodes multiplied by it: each block
  projects its grid nodes and the temporal code of every frame through that layer once per
  call (``CadexCoupling.fused_table``), and a point then costs one weighted gather of 11
  rows (``ompp.model.fast.fused_ops.grid_rows``) instead of a 114 x 56 product per point; a grid
  level with many more nodes than the call has points (``DIRECT_LOOKUPS_PER_NODE``) is
  read directly instead (its bilinear raw features times the layer's columns), so that few
  points do not pay for projecting every node;
- the temporal code of every frame is computed once and shared by all blocks and by both
  halves ``T_i`` and ``T_j^-1``;
- points travel as three (N,) columns, so a block replaces one column instead of stacking a
  new (N, 3) tensor (whose column selections cost zero-filled gradients);
- the piecewise-linear map is one autograd function with a closed-form backward.
It needs integer frame indices (the temporal code is looked up per frame). Which of the two
runs, and whether its operations are numba's kernels or torch's, is the model's
``Backend`` (``ompp.model.backend``), chosen once and passed in.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor, nn

from ompp.config import DeformConfig, GridConfig
from ompp.model.backend import Backend, choose_backend
from ompp.model.fast.fused_ops import (coupling_block, grid_rows,
                                       piecewise_linear_fused)
from ompp.model.grids import SpatialGrids, TemporalGrids, lookup_2d
from ompp.model.piecewise import knots_from_increments, piecewise_linear, piecewise_linear_inverse


DIRECT_LOOKUPS_PER_NODE = 0.25
"""A grid level is read directly (not projected into the table) while the lookups of a call
number fewer than this many per node of the level. Projecting costs S^2 x C x H1
multiply-adds forward and twice backward, a direct lookup C x H1 per point alike plus a
``grid_sample`` and an addition of its own, so the direct read pays only well below one
lookup per node (measured: ``benchmarks/speed/fit_speed.py --parts changes``, figures in
benchmarks/results/time_to_accuracy/measurements.md)."""


class FusedWeights(NamedTuple):
    """What a block's fast path reads from its parameters, built once per call of the stack
    (``CadexCoupling.fused_weights``).

    table: (rows, H1) projected rows (``CadexCoupling.fused_table``) of the grid levels in
    ``levels`` ((side, first row) each), then one row per frame from ``frame_offset``, then
    the two conditioning coordinates' columns. direct: the levels left out of the table,
    each (its grid (C, S, S), the first layer's columns (H1, C) for it): a point reads its
    bilinear raw features and multiplies them by the columns, which for few points costs
    less than projecting every node."""
    table: Tensor
    levels: tuple[tuple[int, int], ...]
    frame_offset: int
    direct: tuple[tuple[Tensor, Tensor], ...]


def mlp(sizes: list[int], leaky_slope: float, final_scale: float) -> nn.Sequential:
    """Linear layers with LeakyReLU between; the last layer starts scaled by ``final_scale``
    (near zero, so that a fresh block is close to the identity)."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.LeakyReLU(leaky_slope))
    last = layers[-1]
    with torch.no_grad():
        last.weight.mul_(final_scale)
        last.bias.zero_()
    return nn.Sequential(*layers)


def replace_column(dim: int, x: Tensor, z: Tensor) -> Tensor:
    """(N, 3) points with coordinate ``dim`` replaced by (N,) ``z`` (a new tensor)."""
    return torch.stack([z if i == dim else x[:, i] for i in range(3)], dim=1)


def coupling_masks(n_blocks: int, generator: torch.Generator) -> list[int]:
    """Index of the coordinate each block changes: concatenated random permutations of
    (0, 1, 2), so that with 6 blocks every coordinate is changed exactly twice."""
    out: list[int] = []
    while len(out) < n_blocks:
        out += torch.randperm(3, generator=generator).tolist()
    return out[:n_blocks]


class CadexCoupling(nn.Module):
    """One CaDeX++ block changing coordinate ``dim`` of (N, 3) points."""

    def __init__(self, dim: int, temporal_dim: int, grids: GridConfig, cfg: DeformConfig):
        super().__init__()
        self.dim = dim
        self.cond = [i for i in range(3) if i != dim]
        self.cfg = cfg
        self.spatial = SpatialGrids(grids)
        n_in = 2 + temporal_dim + self.spatial.out_dim
        self.net = mlp([n_in, *cfg.hidden, 2 * cfg.n_control + 2], cfg.leaky_slope,
                       cfg.init_output_scale)

    def params(self, x: Tensor, t_feat: Tensor):
        """Knots of the 1-D map for each point; depend only on the unchanged coordinates."""
        c = torch.tanh(x[:, self.cond])
        raw = torch.sigmoid(self.net(torch.cat([c, t_feat, self.spatial(c)], dim=1)))
        return knots_from_increments(raw, self.cfg.n_control, self.cfg.min_increment,
                                     self.cfg.max_slope)

    def forward(self, x: Tensor, t_feat: Tensor) -> Tensor:
        """x: (N, 3); t_feat: (N, F) temporal latent. Returns (N, 3)."""
        z = piecewise_linear(x[:, self.dim], *self.params(x, t_feat))
        return replace_column(self.dim, x, z)

    def inverse(self, y: Tensor, t_feat: Tensor) -> Tensor:
        z = piecewise_linear_inverse(y[:, self.dim], *self.params(y, t_feat))
        return replace_column(self.dim, y, z)

    def fused_table(self, temporal_all: Tensor, skip: frozenset[int] = frozenset()
                    ) -> Tensor:
        """(sum S^2 + T + 2, H1) rows whose weighted sums give the first layer's
        pre-activation: every spatial grid node multiplied by the layer's columns for its
        grid (grids whose index is in ``skip`` left out); for each frame its temporal code
        multiplied by the temporal columns, plus the bias; then the columns of the two
        conditioning coordinates. temporal_all: (T, F) temporal code of every frame."""
        lin = self.net[0]
        n_t = temporal_all.shape[1]
        rows, col = [], 2 + n_t
        for k, g in enumerate(self.spatial.grids):
            c = g.shape[0]
            if k not in skip:
                rows.append(g.reshape(c, -1).t() @ lin.weight[:, col:col + c].t())
            col += c
        rows.append(torch.addmm(lin.bias, temporal_all, lin.weight[:, 2:2 + n_t].t()))
        rows.append(lin.weight[:, :2].t())
        return torch.cat(rows, 0)

    def fused_weights(self, temporal_all: Tensor, n_points: int | None = None
                      ) -> FusedWeights:
        """The block's ``FusedWeights`` for ``n_points`` point lookups in all (None: many).
        A grid level of S x S nodes is projected into the table unless the lookups number
        fewer than ``DIRECT_LOOKUPS_PER_NODE`` x S^2; then it is read directly, which takes
        the cost per step that does not depend on the batch down for small batches."""
        lin = self.net[0]
        n_t = temporal_all.shape[1]
        skip, direct, levels, col, offset = set(), [], [], 2 + n_t, 0
        for k, g in enumerate(self.spatial.grids):
            c, side = g.shape[0], g.shape[-1]
            if n_points is not None and n_points < DIRECT_LOOKUPS_PER_NODE * side * side:
                skip.add(k)
                direct.append((g, lin.weight[:, col:col + c]))
            else:
                levels.append((side, offset))
                offset += side * side
            col += c
        return FusedWeights(self.fused_table(temporal_all, frozenset(skip)), tuple(levels),
                            offset, tuple(direct))

    def fused(self, cols: list[Tensor], t: Tensor, weights: FusedWeights, backend: Backend,
              inverse: bool = False) -> list[Tensor]:
        """The block (or its inverse) on points as three (N,) columns, with the block's
        ``fused_weights``; t: (N,) long frame index; ``backend`` says whether the numba
        kernels compute it. Returns the columns, one replaced."""
        u, v = torch.tanh(cols[self.cond[0]]), torch.tanh(cols[self.cond[1]])
        table = weights.table
        n_rows = table.shape[0]
        slope = self.cfg.leaky_slope
        pwl = (self.cfg.n_control, self.cfg.min_increment, self.cfg.max_slope)
        out = list(cols)
        compiled = backend.serves(table)
        if self._one_pass(weights, backend, compiled):
            hidden, last = self.net[2], self.net[4]
            out[self.dim] = coupling_block(
                table, u, v, t + weights.frame_offset, cols[self.dim],
                (hidden.weight, hidden.bias, last.weight, last.bias), weights.levels,
                (n_rows - 2, n_rows - 1), slope, pwl, inverse)
            return out
        # the first layer and its activation in one operation (the activation after the
        # direct levels' share where there are any)
        h = grid_rows(table, u, v, t + weights.frame_offset, weights.levels,
                      linear=(n_rows - 2, n_rows - 1),
                      slope=None if weights.direct else slope, compiled=compiled)
        if weights.direct:
            uv = torch.stack([u, v], 1)
            for grid, columns in weights.direct:
                # grid_sample reads the (C, S, S) grid where it lies: no copy of it in
                # the node-major layout a table needs
                h = h + lookup_2d(grid, uv) @ columns.t()
            h = torch.nn.functional.leaky_relu(h, slope)
        for layer in list(self.net)[2:]:
            h = layer(h)
        out[self.dim] = piecewise_linear_fused(cols[self.dim], h, *pwl, inverse,
                                               compiled=compiled)
        return out

    def _one_pass(self, weights: FusedWeights, backend: Backend, compiled: bool) -> bool:
        """Whether the whole block runs as one compiled pass (``coupling_block``): the
        backend has the block kernel and serves the table, the block has two hidden layers
        (the first is the table's), and every grid level is in the table."""
        return (backend.block_kernel and compiled and len(self.cfg.hidden) == 2
                and not weights.direct)


class AffineCoupling(nn.Module):
    """OmniMotion-style block: ``z' = k z + b`` with ``(k, b)`` from a global MLP."""

    def __init__(self, dim: int, temporal_dim: int, grids: GridConfig, cfg: DeformConfig):
        super().__init__()
        self.dim = dim
        self.cond = [i for i in range(3) if i != dim]
        self.max_log_scale = cfg.affine_max_log_scale
        self.net = mlp([2 + temporal_dim, *cfg.affine_hidden, 2], cfg.leaky_slope,
                       cfg.init_output_scale)

    def params(self, x: Tensor, t_feat: Tensor) -> tuple[Tensor, Tensor]:
        out = self.net(torch.cat([torch.tanh(x[:, self.cond]), t_feat], dim=1))
        return torch.exp(self.max_log_scale * torch.tanh(out[:, 0])), out[:, 1]

    def forward(self, x: Tensor, t_feat: Tensor) -> Tensor:
        k, b = self.params(x, t_feat)
        return replace_column(self.dim, x, k * x[:, self.dim] + b)

    def inverse(self, y: Tensor, t_feat: Tensor) -> Tensor:
        k, b = self.params(y, t_feat)
        return replace_column(self.dim, y, (y[:, self.dim] - b) / k)


BLOCKS = {"cadex++": CadexCoupling, "affine": AffineCoupling}


class Deformation(nn.Module):
    """``T_t``: frame-t space -> canonical space, and its exact inverse.

    Points are in the normalised scene space (``ompp.common.camera.SceneBound``), shape (N, 3).
    ``backend``: how it computes (default: ``choose_backend(cfg)`` for a CPU).
    """

    def __init__(self, n_frames: int, grids: GridConfig, cfg: DeformConfig, seed: int = 0,
                 backend: Backend | None = None):
        super().__init__()
        if cfg.block not in BLOCKS:
            raise ValueError(f"unknown coupling block {cfg.block!r}: expected {list(BLOCKS)}")
        if cfg.impl not in ("fast", "reference"):
            raise ValueError(f"unknown deformation impl {cfg.impl!r}: expected 'fast' or "
                             "'reference'")
        self.temporal = TemporalGrids(n_frames, grids)
        gen = torch.Generator().manual_seed(seed)
        block = BLOCKS[cfg.block]
        self.blocks = nn.ModuleList(block(d, self.temporal.out_dim, grids, cfg)
                                    for d in coupling_masks(cfg.n_blocks, gen))
        self.backend = backend or choose_backend(cfg)
        if self.backend.fused and block is not CadexCoupling:
            raise ValueError(f"backend {self.backend.name}: the fast path exists for the "
                             f"CaDeX++ block only, found block {cfg.block!r}")

    @property
    def fused(self) -> bool:
        """Whether the fast path runs (the backend's choice)."""
        return self.backend.fused

    def finest_grids(self) -> list[nn.Parameter]:
        """The finest temporal grid and each block's finest spatial grid (what
        ``train.coarse_start`` holds at its start)."""
        spatial = [blk.spatial.grids[-1] for blk in self.blocks if hasattr(blk, "spatial")]
        return [self.temporal.grids[-1], *spatial]

    def _use_fused(self, *ts: Tensor) -> bool:
        """The backend's path. Fractional frames (which interpolate the temporal code)
        exist on the reference path only: the fast one takes float frame indices that are
        whole numbers (checked here, one read, outside the fit, which passes integers) and
        refuses the others rather than rounding them."""
        if not self.fused:
            return False
        if any(t.is_floating_point() and not torch.equal(t, t.round()) for t in ts):
            raise ValueError(f"frame indices: expected whole frames on the "
                             f"{self.backend.name} backend (fractional frames need "
                             "deform.impl='reference'), found fractional ones")
        return True

    def _tables(self, device, n_points: int) -> list[FusedWeights]:
        """Each block's ``FusedWeights`` for ``n_points`` lookups (points times passes)."""
        f = self.temporal(torch.arange(self.temporal.n_frames, device=device))
        return [blk.fused_weights(f, n_points) for blk in self.blocks]

    def _fused_pass(self, cols: list[Tensor], t: Tensor, tables: list[FusedWeights],
                    inverse: bool) -> list[Tensor]:
        order = range(len(self.blocks))
        for k in (reversed(order) if inverse else order):
            cols = self.blocks[k].fused(cols, t.long(), tables[k], self.backend, inverse)
        return cols

    def to_canonical(self, x: Tensor, t: Tensor) -> Tensor:
        """x: (N, 3) in frame t (N,) -> (N, 3) canonical."""
        if self._use_fused(t):
            return torch.stack(self._fused_pass(list(x.unbind(1)), t,
                                                self._tables(x.device, len(x)), False), 1)
        f = self.temporal(t)
        for blk in self.blocks:
            x = blk(x, f)
        return x

    def from_canonical(self, u: Tensor, t: Tensor) -> Tensor:
        """u: (N, 3) canonical -> (N, 3) in frame t (N,)."""
        if self._use_fused(t):
            return torch.stack(self._fused_pass(list(u.unbind(1)), t,
                                                self._tables(u.device, len(u)), True), 1)
        f = self.temporal(t)
        for blk in reversed(self.blocks):
            u = blk.inverse(u, f)
        return u

    def forward(self, x: Tensor, t_src: Tensor, t_dst: Tensor) -> Tensor:
        """Carry (N, 3) points from frames t_src to frames t_dst: T_dst^-1(T_src(x))."""
        if self._use_fused(t_src, t_dst):
            # one set of tables serves both halves
            tables = self._tables(x.device, 2 * len(x))
            cols = self._fused_pass(list(x.unbind(1)), t_src, tables, False)
            return torch.stack(self._fused_pass(cols, t_dst, tables, True), 1)
        return self.from_canonical(self.to_canonical(x, t_src), t_dst)
