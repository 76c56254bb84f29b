"""The tracking function of the paper: lift with the depth map, deform, project (eq. ours_corr),
and the one interface through which the fit asks for its predictions (``predict``)."""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor, nn

from ompp.common.camera import Pinhole, SceneBound, project, scene_bound, unproject
from ompp.config import TrackerConfig
from ompp.model.backend import Backend, choose_backend
from ompp.model.bijections import Deformation
from ompp.model.depth_maps import DepthMaps


class DepthLookups(NamedTuple):
    """What the depth terms of the loss read at the targets, each (N,) or (N, 2): the
    optimised depth ``d_dst``, the prior's ``d_prior``, and their finite-difference
    gradients (x, y) ``grad`` and ``grad_prior`` (the prior's without gradients)."""

    d_dst: Tensor
    d_prior: Tensor
    grad: Tensor
    grad_prior: Tensor


class Prediction(NamedTuple):
    """``TrackerModel.predict``'s answer: ``points`` (N, 3) camera-space points in frames
    t_dst, and the ``depth`` lookups at the targets (None when not asked for)."""

    points: Tensor
    depth: DepthLookups | None


class TrackerModel(nn.Module):
    """Depth maps + deformation for one video of ``n_frames`` frames of ``width`` x ``height``."""

    def __init__(self, prior: Tensor, cfg: TrackerConfig, seed: int,
                 bound: SceneBound | None = None, backend: Backend | None = None):
        """``prior`` (T, H, W) depth; ``seed`` draws the deformation's initial parameters and
        the coupling blocks' coordinate order; ``backend`` is how it computes (default:
        ``choose_backend(cfg.deform)`` for a CPU; the fit chooses for its device)."""
        super().__init__()
        n_frames, height, width = prior.shape
        self.backend = backend or choose_backend(cfg.deform)
        self.cam = Pinhole(width, height, cfg.camera.fov_deg)
        self.depth = DepthMaps(prior, cfg.depth.map_scale, cfg.depth.optimise,
                               cfg.depth.values, cfg.depth.sampling,
                               compiled=self.backend.compiled)
        self.bound = bound or initial_bound(prior, self.cam, cfg.camera.scene_bound_fraction)
        self.deform = Deformation(n_frames, cfg.grids, cfg.deform, seed=seed,
                                  backend=self.backend)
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

    def predict(self, t_src: Tensor, xy_src: Tensor, t_dst: Tensor, xy_dst: Tensor,
                with_depth: bool) -> Prediction:
        """What the loss compares with a batch of correspondences: the (N, 2) pixels
        ``xy_src`` of (N,) frames ``t_src`` carried into frames ``t_dst`` as camera-space
        points (N, 3), and, ``with_depth``, the depth lookups at the (N, 2) targets
        ``xy_dst``. The same values on every backend; the fast one reads every lookup of
        the optimised maps in one call (source, target and its two neighbours) and the
        prior's in another."""
        if not with_depth or not self.backend.fused:
            points = self.bound.denormalise(self.deform(self.lift(t_src, xy_src), t_src, t_dst))
            if not with_depth:
                return Prediction(points, None)
            d = self.depth
            return Prediction(points, DepthLookups(
                d.sample(t_dst, xy_dst), d.sample_prior(t_dst, xy_dst),
                d.gradients(t_dst, xy_dst), d.gradients(t_dst, xy_dst, prior=True)))
        depth = self.depth
        right, down = depth.neighbour_offsets(xy_dst)
        d_src, d_dst, d_right, d_down = depth.sample_many(
            [(t_src, xy_src), (t_dst, xy_dst), (t_dst, right), (t_dst, down)])
        with torch.no_grad():
            p_dst, p_right, p_down = depth.sample_many(
                [(t_dst, xy_dst), (t_dst, right), (t_dst, down)], prior=True)
        u = self.deform(self.lift(t_src, xy_src, d_src), t_src, t_dst)
        grad = torch.stack([d_right - d_dst, d_down - d_dst], 1)
        grad_prior = torch.stack([p_right - p_dst, p_down - p_dst], 1)
        return Prediction(self.bound.denormalise(u),
                          DepthLookups(d_dst, p_dst, grad, grad_prior))


def initial_bound(prior: Tensor, cam: Pinhole, fraction: float, max_points: int = 200_000
                  ) -> SceneBound:
    """Scene bound of the back-projected prior of every frame (subsampled evenly)."""
    n, h, w = prior.shape
    step = max(1, int((n * h * w / max_points) ** 0.5))
    ys, xs = torch.meshgrid(torch.arange(0, h, step), torch.arange(0, w, step), indexing="ij")
    xy = torch.stack([xs.flatten(), ys.flatten()], 1).float()
    pts = [unproject(xy, prior[i, ys.flatten(), xs.flatten()].float(), cam) for i in range(n)]
    return scene_bound(torch.cat(pts), fraction)
