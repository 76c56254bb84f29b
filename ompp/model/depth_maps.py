"""Per-frame optimisable depth maps, initialised from a depth prior."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ompp.common.device import constant

from ompp.model.fast.sampling_ops import sample_frames, sample_frames_nearest, sample_maps

MIN_LINEAR_DEPTH = 1e-4
"""Linear maps are read clamped at this depth: a step may push a value through zero."""


def downsample(depth: Tensor, scale: float, mode: str = "area") -> Tensor:
    """(T, H, W) -> (T, h, w) with h = round(H * scale) (at least 2), area-averaged or
    (``mode="nearest"``) nearest-neighbour."""
    n, h, w = depth.shape
    size = (max(2, round(h * scale)), max(2, round(w * scale)))
    return F.interpolate(depth[:, None], size=size, mode=mode)[:, 0]


class DepthMaps(nn.Module):
    """Depth of every frame at ``scale`` of the frame resolution, stored as log-depth or as
    depth (``values``) and read bilinearly or at the nearest map pixel (``sampling``).

    Positions are pixels (x, y) of the full ``width`` x ``height`` frame. ``compiled``: the
    batched lookups (``sample_many``) run numba's kernel where it serves the maps (the
    backend's choice, ``ompp.model.backend``), else torch operations.
    """

    def __init__(self, prior: Tensor, scale: float, optimise: bool = True,
                 values: str = "log", sampling: str = "bilinear", compiled: bool = False):
        super().__init__()
        if prior.ndim != 3 or not bool((prior > 0).all()):
            raise ValueError(f"expected a positive (T, H, W) depth prior, got {tuple(prior.shape)}")
        if values not in ("log", "linear") or sampling not in ("bilinear", "nearest"):
            raise ValueError(f"expected values 'log'|'linear' and sampling 'bilinear'|'nearest',"
                             f" got {values!r}, {sampling!r}")
        self.height, self.width = prior.shape[1:]
        self.values, self.sampling = values, sampling
        self.compiled = compiled
        low = downsample(prior.float(), scale, "area" if sampling == "bilinear" else "nearest")
        stored = low.log() if values == "log" else low
        self.register_buffer("prior_maps", stored.clone())
        self.maps = nn.Parameter(stored.clone(), requires_grad=optimise)

    @property
    def step_px(self) -> tuple[float, float]:
        """One map pixel in frame pixels (x, y): the finite-difference step."""
        h, w = self.maps.shape[1:]
        return (self.width - 1) / max(w - 1, 1), (self.height - 1) / max(h - 1, 1)

    def _read(self, maps: Tensor, t: Tensor, xy: Tensor, batched: bool = False) -> Tensor:
        if self.sampling == "nearest":
            v = sample_frames_nearest(maps, t, xy, self.width, self.height)
        elif batched:
            v = sample_maps(maps, t, xy, self.width, self.height, self.compiled)
        else:
            v = sample_frames(maps, t, xy, self.width, self.height)
        return v.exp() if self.values == "log" else v.clamp(min=MIN_LINEAR_DEPTH)

    def sample(self, t: Tensor, xy: Tensor) -> Tensor:
        """Optimised depth at (N,) frames and (N, 2) pixels. Returns (N,)."""
        return self._read(self.maps, t, xy)

    def sample_prior(self, t: Tensor, xy: Tensor) -> Tensor:
        return self._read(self.prior_maps, t, xy)

    def sample_many(self, points: list[tuple[Tensor, Tensor]], prior: bool = False
                    ) -> list[Tensor]:
        """``sample`` (or ``sample_prior``) of several sets of (N_k,) frames and (N_k, 2)
        pixels in one lookup (the fast path's, ``ompp.model.fast.sampling_ops.sample_maps``,
        compiled with ``compiled``): its backward fills and scatters into the maps once, not
        once per set. Returns one (N_k,) tensor per set."""
        t = torch.cat([p[0] for p in points])
        xy = torch.cat([p[1] for p in points])
        d = self._read(self.prior_maps if prior else self.maps, t, xy, batched=True)
        return list(d.split([len(p[0]) for p in points]))

    def neighbour_offsets(self, xy: Tensor) -> tuple[Tensor, Tensor]:
        """xy shifted one map pixel right and one down: the finite-difference positions."""
        sx, sy = self.step_px
        return xy + constant((sx, 0.0), xy), xy + constant((0.0, sy), xy)

    def gradients(self, t: Tensor, xy: Tensor, prior: bool = False) -> Tensor:
        """Forward-difference spatial gradient of depth per map pixel. Returns (N, 2)."""
        sx, sy = self.step_px
        f = self.sample_prior if prior else self.sample
        d = f(t, xy)
        dx = f(t, xy + constant((sx, 0.0), xy)) - d
        dy = f(t, xy + constant((0.0, sy), xy)) - d
        return torch.stack([dx, dy], dim=1)

    def full(self, prior: bool = False) -> Tensor:
        """All optimised maps (``prior``: the prior's) at storage resolution as depth,
        (T, h, w)."""
        m = self.prior_maps if prior else self.maps
        return m.exp() if self.values == "log" else m.clamp(min=MIN_LINEAR_DEPTH)


def fit_depth(maps: DepthMaps, t: Tensor, xy: Tensor, target: Tensor, steps: int,
              lr: float = 0.05) -> list[float]:
    """Move ``maps`` towards depth ``target`` (N,) at frames ``t`` (N,) and pixels ``xy``
    (N, 2) with ``steps`` Adam steps on the mean absolute log-depth error, as the fit's
    depth terms do, and return the loss at each step: a few steps show which map nodes a
    correspondence reaches (only those around its pixels, bilinearly)."""
    opt = torch.optim.Adam([maps.maps], lr=lr)
    losses = []
    for _ in range(steps):
        opt.zero_grad(set_to_none=True)
        loss = (maps.sample(t, xy).log() - target.log()).abs().mean()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    return losses
