"""Sub-pixel sampling of per-frame maps: the one place pixels meet ``[-1, 1]`` coordinates."""

from __future__ import annotations

import torch
from torch import Tensor

from ompp.common.device import constant

from ompp.model.fast import kernels


def pixels_to_unit(xy: Tensor, width: int, height: int) -> Tensor:
    """(..., 2) pixel (x, y) with centres at integers -> (..., 2) in [-1, 1] (corner-aligned)."""
    scale = constant((2.0 / max(width - 1, 1), 2.0 / max(height - 1, 1)), xy)
    return xy * scale - 1.0


def _map_pixels(xy: Tensor, width: int, height: int, w: int, h: int) -> tuple[Tensor, Tensor]:
    """(N, 2) frame pixels -> (N,) x and (N,) y in map pixels of a corner-aligned w x h map,
    clamped to the map (the clamp passes no gradient beyond the border)."""
    u = pixels_to_unit(xy, width, height)
    px = ((u[:, 0] + 1) * 0.5 * (w - 1)).clamp(0, w - 1)
    py = ((u[:, 1] + 1) * 0.5 * (h - 1)).clamp(0, h - 1)
    return px, py


class _SampleMaps(torch.autograd.Function):
    @staticmethod
    def forward(ctx, maps, t, px, py):
        ctx.save_for_backward(maps, t, px, py)
        return kernels.map_forward(maps, t, px, py)

    @staticmethod
    def backward(ctx, g):
        maps, t, px, py = ctx.saved_tensors
        grad_maps, grad_px, grad_py = kernels.map_backward(maps, t, px, py, g.contiguous())
        return grad_maps, None, grad_px, grad_py


def sample_maps(maps: Tensor, t: Tensor, xy: Tensor, width: int, height: int,
                compiled: bool = False) -> Tensor:
    """``sample_frames`` of single-channel maps (T, h, w) in one compiled pass forward and
    one backward where ``compiled`` (the backend's choice) and ``ompp.model.fast.kernels``
    serves them (float32 on a CPU with numba), else ``sample_frames`` itself. The
    reference's four gathers each zero-fill and add a gradient the size of all the maps;
    here one scatter fills one (measured in
    benchmarks/results/time_to_accuracy/measurements.md). Same values and gradients up to
    float32 rounding."""
    if maps.dim() != 3 or not (compiled and kernels.serves(maps)):
        return sample_frames(maps, t, xy, width, height)
    px, py = _map_pixels(xy, width, height, maps.shape[2], maps.shape[1])
    return _SampleMaps.apply(maps, t.long(), px, py)


def sample_frames(maps: Tensor, t: Tensor, xy: Tensor, width: int, height: int) -> Tensor:
    """Bilinearly sample per-frame maps at sub-pixel positions, clamped at the border.

    maps: (T, h, w) or (T, C, h, w), stored at any resolution covering the full frame;
    t: (N,) integer frame index; xy: (N, 2) pixel (x, y) of a ``width`` x ``height`` frame.
    Returns (N,) or (N, C). Gradients flow to ``maps`` and to ``xy``.
    """
    squeeze = maps.dim() == 3
    if squeeze:
        maps = maps.unsqueeze(1)
    n_frames, channels, h, w = maps.shape
    # [-1, 1] -> map pixel coordinates (corner-aligned, so nodes sit on the frame corners)
    px, py = _map_pixels(xy, width, height, w, h)
    x0 = px.detach().floor().clamp(max=max(w - 2, 0)).long()
    y0 = py.detach().floor().clamp(max=max(h - 2, 0)).long()
    x1 = (x0 + 1).clamp(max=w - 1)
    y1 = (y0 + 1).clamp(max=h - 1)
    fx = (px - x0).unsqueeze(1)
    fy = (py - y0).unsqueeze(1)
    flat = maps.permute(0, 2, 3, 1).reshape(n_frames * h * w, channels)
    base = t.long() * (h * w)

    def at(yy, xx):
        return flat[base + yy * w + xx]

    out = (at(y0, x0) * (1 - fx) * (1 - fy) + at(y0, x1) * fx * (1 - fy)
           + at(y1, x0) * (1 - fx) * fy + at(y1, x1) * fx * fy)
    return out[:, 0] if squeeze else out


def sample_frames_nearest(maps: Tensor, t: Tensor, xy: Tensor, width: int, height: int
                          ) -> Tensor:
    """``sample_frames`` at the nearest map pixel instead of bilinearly (the release's
    depth lookups). Gradients flow to ``maps`` only. Shapes as ``sample_frames``."""
    squeeze = maps.dim() == 3
    if squeeze:
        maps = maps.unsqueeze(1)
    n_frames, channels, h, w = maps.shape
    u = pixels_to_unit(xy, width, height)
    px = ((u[:, 0] + 1) * 0.5 * (w - 1)).detach().round().clamp(0, w - 1).long()
    py = ((u[:, 1] + 1) * 0.5 * (h - 1)).detach().round().clamp(0, h - 1).long()
    flat = maps.permute(0, 2, 3, 1).reshape(n_frames * h * w, channels)
    out = flat[t.long() * (h * w) + py * w + px]
    return out[:, 0] if squeeze else out
