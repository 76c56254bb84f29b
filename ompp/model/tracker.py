"""The tracking function of the paper: lift with the depth map, deform, project (eq. ours_corr)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from ompp.common.camera import Pinhole, SceneBound, project, scene_bound, unproject
from ompp.config import TrackerConfig
from ompp.model.bijections import Deformation
from ompp.model.depth_maps import DepthMaps


class TrackerModel(nn.Module):
    """Depth maps + deformation for one video of ``n_frames`` frames of ``width`` x ``height``."""

    def __init__(self, prior: Tensor, cfg: TrackerConfig, seed: int,
                 bound: SceneBound | None = None):
        """``prior`` (T, H, W) depth; ``seed`` draws the deformation's initial parameters and
        the coupling blocks' coordinate order."""
        super().__init__()
        n_frames, height, width = prior.shape
        self.cam = Pinhole(width, height, cfg.camera.fov_deg)
        self.depth = DepthMaps(prior, cfg.depth.map_scale, cfg.depth.optimise,
                               cfg.depth.values, cfg.depth.sampling)
        self.bound = bound or initial_bound(prior, self.cam, cfg.camera.scene_bound_fraction)
        self.deform = Deformation(n_frames, cfg.grids, cfg.deform, seed=seed)
        self.n_frames = n_frames

    def lift(self, t: Tensor, xy: Tensor, depth: Tensor | None = None) -> Tensor:
        """(N,) frames and (N, 2) pixels -> (N, 3) normalised scene points."""
        d = self.depth.sample(t, xy) if depth is None else depth
        return self.bound.normalise(unproject(xy, d, self.cam))

    def lower(self, u: Tensor) -> tuple[Tensor, Tensor]:
        """(N, 3) normalised points -> pixels (N, 2) and camera depth (N,)."""
        return project(self.bound.denormalise(u), self.cam)

    def carry(self, t_src: Tensor, xy: Tensor, t_dst: Tensor) -> tuple[Tensor, Tensor]:
        """Pixels (N, 2) of frames t_src -> pixels (N, 2) and depth (N,) in frames t_dst."""
        return self.lower(self.deform(self.lift(t_src, xy), t_src, t_dst))


def initial_bound(prior: Tensor, cam: Pinhole, fraction: float, max_points: int = 200_000
                  ) -> SceneBound:
    """Scene bound of the back-projected prior of every frame (subsampled evenly)."""
    n, h, w = prior.shape
    step = max(1, int((n * h * w / max_points) ** 0.5))
    ys, xs = torch.meshgrid(torch.arange(0, h, step), torch.arange(0, w, step), indexing="ij")
    xy = torch.stack([xs.flatten(), ys.flatten()], 1).float()
    pts = [unproject(xy, prior[i, ys.flatten(), xs.flatten()].float(), cam) for i in range(n)]
    return scene_bound(torch.cat(pts), fraction)
