"""Per-frame optimisable depth maps, initialised from a depth prior."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ompp.sampling_ops import sample_frames


def downsample(depth: Tensor, scale: float) -> Tensor:
    """(T, H, W) -> (T, h, w) with h = round(H * scale) (at least 2), area-averaged."""
    n, h, w = depth.shape
    size = (max(2, round(h * scale)), max(2, round(w * scale)))
    return F.interpolate(depth[:, None], size=size, mode="area")[:, 0]


class DepthMaps(nn.Module):
    """Depth of every frame, stored as log-depth at ``scale`` of the frame resolution.

    Positions are pixels (x, y) of the full ``width`` x ``height`` frame.
    """

    def __init__(self, prior: Tensor, scale: float, optimise: bool = True):
        super().__init__()
        if prior.ndim != 3 or not bool((prior > 0).all()):
            raise ValueError(f"expected a positive (T, H, W) depth prior, got {tuple(prior.shape)}")
        self.height, self.width = prior.shape[1:]
        low = downsample(prior.float(), scale)
        self.register_buffer("prior_log", low.log())
        self.log_depth = nn.Parameter(low.log().clone(), requires_grad=optimise)

    @property
    def step_px(self) -> tuple[float, float]:
        """One map pixel in frame pixels (x, y): the finite-difference step."""
        h, w = self.log_depth.shape[1:]
        return (self.width - 1) / max(w - 1, 1), (self.height - 1) / max(h - 1, 1)

    def sample(self, t: Tensor, xy: Tensor) -> Tensor:
        """Optimised depth at (N,) frames and (N, 2) pixels. Returns (N,)."""
        return sample_frames(self.log_depth, t, xy, self.width, self.height).exp()

    def sample_prior(self, t: Tensor, xy: Tensor) -> Tensor:
        return sample_frames(self.prior_log, t, xy, self.width, self.height).exp()

    def sample_many(self, points: list[tuple[Tensor, Tensor]], prior: bool = False
                    ) -> list[Tensor]:
        """``sample`` (or ``sample_prior``) of several sets of (N_k,) frames and (N_k, 2)
        pixels in one lookup: its backward fills and scatters into the maps once, not once
        per set. Returns one (N_k,) tensor per set."""
        maps = self.prior_log if prior else self.log_depth
        t = torch.cat([p[0] for p in points])
        xy = torch.cat([p[1] for p in points])
        d = sample_frames(maps, t, xy, self.width, self.height).exp()
        return list(d.split([len(p[0]) for p in points]))

    def neighbour_offsets(self, xy: Tensor) -> tuple[Tensor, Tensor]:
        """xy shifted one map pixel right and one down: the finite-difference positions."""
        sx, sy = self.step_px
        return xy + xy.new_tensor([sx, 0.0]), xy + xy.new_tensor([0.0, sy])

    def gradients(self, t: Tensor, xy: Tensor, prior: bool = False) -> Tensor:
        """Forward-difference spatial gradient of depth per map pixel. Returns (N, 2)."""
        sx, sy = self.step_px
        f = self.sample_prior if prior else self.sample
        d = f(t, xy)
        dx = f(t, xy + xy.new_tensor([sx, 0.0])) - d
        dy = f(t, xy + xy.new_tensor([0.0, sy])) - d
        return torch.stack([dx, dy], dim=1)

    def full(self) -> Tensor:
        """All optimised maps at storage resolution, (T, h, w)."""
        return self.log_depth.exp()
