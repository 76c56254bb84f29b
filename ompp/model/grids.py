"""Multi-resolution latent feature grids: 1-D over time, 2-D over space (paper eq. ours_local).

Grid nodes are corner-aligned: a temporal grid of resolution r has nodes at frames
``k * (T - 1) / (r - 1)``; a spatial grid of side s has nodes at ``-1 + 2 k / (s - 1)``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ompp.config import GridConfig


def temporal_resolutions(n_frames: int, cfg: GridConfig) -> list[int]:
    """Temporal grid resolutions for a video of ``n_frames`` (>= 2).

    The release uses ``[T//20, 5*(T//20), 13*(T//20)]``, which is 0 below 20 frames; we keep
    its ratios, floor the base at 1 and clamp every resolution to ``[min_resolution, T]``;
    ``temporal_per_frame`` adds a grid of T nodes, one per frame.
    """
    if n_frames < 2:
        raise ValueError(f"temporal grids need at least 2 frames, got {n_frames}")
    base = max(1, n_frames // cfg.temporal_divisor)
    out = [int(min(max(m * base, cfg.min_resolution), max(n_frames, cfg.min_resolution)))
           for m in cfg.temporal_multipliers]
    if cfg.temporal_per_frame:
        out.append(max(n_frames, cfg.min_resolution))
    return out


def lookup_1d(grid: Tensor, s: Tensor) -> Tensor:
    """Linear lookup of a 1-D grid. grid: (C, R); s: (N,) in [0, 1]. Returns (N, C)."""
    channels, res = grid.shape
    pos = s.clamp(0, 1) * (res - 1)
    i0 = pos.detach().floor().clamp(max=res - 2).long()
    frac = (pos - i0).unsqueeze(1)
    g = grid.t()
    return g[i0] * (1 - frac) + g[i0 + 1] * frac


def lookup_2d(grid: Tensor, uv: Tensor) -> Tensor:
    """Bilinear lookup of a 2-D grid. grid: (C, S, S); uv: (N, 2) in [-1, 1]. Returns (N, C)."""
    out = F.grid_sample(grid.unsqueeze(0), uv.view(1, -1, 1, 2), mode="bilinear",
                        padding_mode="border", align_corners=True)
    return out[0, :, :, 0].t()


class TemporalGrids(nn.Module):
    """Concatenated multi-resolution 1-D grids over frame index: psi_T(t)."""

    def __init__(self, n_frames: int, cfg: GridConfig):
        super().__init__()
        self.n_frames = n_frames
        self.resolutions = temporal_resolutions(n_frames, cfg)
        self.grids = nn.ParameterList(
            nn.Parameter(torch.randn(cfg.temporal_channels, r) * cfg.temporal_init_std)
            for r in self.resolutions)

    @property
    def out_dim(self) -> int:
        return sum(g.shape[0] for g in self.grids)

    def forward(self, t: Tensor) -> Tensor:
        """t: (N,) frame index (float or int). Returns (N, out_dim)."""
        s = t.float() / max(self.n_frames - 1, 1)
        return torch.cat([lookup_1d(g, s) for g in self.grids], dim=1)


class SpatialGrids(nn.Module):
    """Concatenated multi-resolution 2-D grids over two coordinates in [-1, 1]: phi_S(a, b)."""

    def __init__(self, cfg: GridConfig):
        super().__init__()
        self.grids = nn.ParameterList(
            nn.Parameter(torch.randn(cfg.spatial_channels, s, s) * cfg.spatial_init_std)
            for s in cfg.spatial_resolutions)

    @property
    def out_dim(self) -> int:
        return sum(g.shape[0] for g in self.grids)

    def forward(self, uv: Tensor) -> Tensor:
        """uv: (N, 2) in [-1, 1]. Returns (N, out_dim)."""
        return torch.cat([lookup_2d(g, uv) for g in self.grids], dim=1)


def fit_grid_1d(s: Tensor, values: Tensor, resolution: int) -> Tensor:
    """The 1-D grid (1, resolution) whose ``lookup_1d`` at ``s`` (N,) in [0, 1] is closest,
    in least squares, to ``values`` (N,): what a fit converges to when a grid alone explains
    a signal. The lookup is linear in the nodes, so this is one linear solve."""
    if resolution < 2:
        raise ValueError(f"a 1-D grid needs at least 2 nodes, got {resolution}")
    basis = lookup_1d(torch.eye(resolution, dtype=values.dtype), s)        # (N, R)
    return torch.linalg.lstsq(basis, values.unsqueeze(1)).solution.t()


def fit_grid_2d(uv: Tensor, values: Tensor, side: int) -> Tensor:
    """The 2-D grid (1, side, side) whose ``lookup_2d`` at ``uv`` (N, 2) in [-1, 1] is
    closest, in least squares, to ``values`` (N,). One linear solve over side**2 nodes (meant
    for the sides of a notebook figure, up to about 64)."""
    if side < 2:
        raise ValueError(f"a 2-D grid needs at least 2 nodes per side, got {side}")
    eye = torch.eye(side * side, dtype=values.dtype).view(side * side, side, side)
    basis = lookup_2d(eye, uv)                                              # (N, side**2)
    return torch.linalg.lstsq(basis, values.unsqueeze(1)).solution.view(1, side, side)
