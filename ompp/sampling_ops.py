"""Sub-pixel sampling of per-frame maps: the one place pixels meet ``[-1, 1]`` coordinates."""

from __future__ import annotations

from torch import Tensor


def pixels_to_unit(xy: Tensor, width: int, height: int) -> Tensor:
    """(..., 2) pixel (x, y) with centres at integers -> (..., 2) in [-1, 1] (corner-aligned)."""
    scale = xy.new_tensor([2.0 / max(width - 1, 1), 2.0 / max(height - 1, 1)])
    return xy * scale - 1.0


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
    u = pixels_to_unit(xy, width, height)
    # [-1, 1] -> map pixel coordinates (corner-aligned, so nodes sit on the frame corners)
    px = ((u[:, 0] + 1) * 0.5 * (w - 1)).clamp(0, w - 1)
    py = ((u[:, 1] + 1) * 0.5 * (h - 1)).clamp(0, h - 1)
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
