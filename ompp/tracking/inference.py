"""Tracking queries with a fitted model: positions in every frame and visibility.

Visibility combines leaving the image with one of two tests, or either, or both
(``InferenceConfig.occlusion``):

- depth test (the paper): the mapped point is occluded in frame j when the optimised depth at
  its predicted pixel lies in front of it by more than ``eps_d`` (camera depth units, those of
  the depth maps, as the release), or by more than ``eps_rel`` of that depth
  (``depth_test="relative"``, for depth of unknown scale);
- cycle test (weight-free): lift the predicted pixel with frame j's own depth, carry it back
  to the query frame; the point is occluded when it does not come back to the query pixel.
  Where a different surface covers the predicted pixel, that surface maps elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
from torch import Tensor

from ompp.common.checks import real_array
from ompp.common.errors import OmppInputError
from ompp.common.pixels import in_frame
from ompp.common.progress import Progress
from ompp.common.units import scaled_threshold
from ompp.config import InferenceConfig
from ompp.model.tracker import TrackerModel
from ompp.tracking.queries import dense_queries, grid_queries, occlusion_grid, occlusion_grid_shape


def validate_queries(queries: np.ndarray, n_frames: int, width: int, height: int) -> np.ndarray:
    """(Q, 3) rows (t, x, y) inside the video, else OmppInputError naming the first bad row."""
    q = real_array(queries, "queries")
    if q.ndim != 2 or q.shape[1] != 3 or len(q) == 0:
        raise OmppInputError(f"expected queries of shape (Q>0, 3) as rows t, x, y; got {q.shape}")
    if not np.isfinite(q).all():
        raise OmppInputError("queries contain NaN or infinite values")
    bad_t = (q[:, 0] < 0) | (q[:, 0] > n_frames - 1) | (q[:, 0] != np.round(q[:, 0]))
    if bad_t.any():
        k = int(np.flatnonzero(bad_t)[0])
        raise OmppInputError(f"query {k} has frame t={q[k, 0]:g}: expected an integer in "
                             f"[0, {n_frames - 1}]")
    bad_xy = ~in_frame(q[:, 1:], width, height)
    if bad_xy.any():
        k = int(np.flatnonzero(bad_xy)[0])
        raise OmppInputError(f"query {k} at (x={q[k, 1]:g}, y={q[k, 2]:g}) is outside the "
                             f"{width}x{height} frame")
    return q


def outside(xy: Tensor, width: int, height: int) -> Tensor:
    """(N,) bool: the point lies off the frame's area (``ompp.common.pixels``)."""
    return ~in_frame(xy, width, height)


def bound_positions(xy: Tensor, width: int, height: int, frames: float) -> Tensor:
    """(N, 2) pixels (x, y) -> the same, non-finite ones at the frame's centre and all
    within ``frames`` frame widths (heights) of the image."""
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    x = torch.nan_to_num(xy[:, 0], nan=cx).clamp(-frames * width, (1 + frames) * width - 1)
    y = torch.nan_to_num(xy[:, 1], nan=cy).clamp(-frames * height, (1 + frames) * height - 1)
    return torch.stack([x, y], 1)


def hold_position(xy: Tensor, bad: Tensor, qt: Tensor) -> Tensor:
    """Tracks (Q, T, 2) whose ``bad`` (Q, T) frames take the position of the nearest frame
    towards the query frame ``qt`` (Q,) that is not bad (the query frame never is)."""
    n = xy.shape[1]
    t = torch.arange(n, device=xy.device).expand_as(bad)
    good = ~bad | (t == qt[:, None])
    before = torch.where(good, t, -1).cummax(1).values      # last good frame at or before t
    after = torch.where(good, t, n).flip(1).cummin(1).values.flip(1)   # first at or after
    src = torch.where(t >= qt[:, None], before, after)
    return xy.gather(1, src[..., None].expand(-1, -1, 2))


@torch.no_grad()
def hidden_by_depth(z, surface, cfg: InferenceConfig):
    """The depth test: True where a point at camera depth ``z`` lies behind the ``surface``
    depth at the pixel it lands on, by more than ``cfg.eps_d`` (``depth_test`` "absolute")
    or by more than ``cfg.eps_rel`` of the surface's depth ("relative"). Arrays or tensors
    of one shape."""
    if cfg.depth_test == "absolute":
        return z - surface > cfg.eps_d
    return z > surface * (1 + cfg.eps_rel)


def occlusion_evidence(model: TrackerModel, t_src: Tensor, xy: Tensor, t_dst: Tensor,
                       cfg: InferenceConfig, canonical: Tensor | None = None
                       ) -> tuple[Tensor, Tensor, Tensor, Tensor | None, Tensor | None]:
    """Carry N points and measure what the occlusion tests read.

    Returns xy (N, 2) in frames ``t_dst`` (finite and within ``cfg.max_off_frame`` frames
    of the image), off (N,) bool (outside the image, behind the camera or not finite),
    unusable (N,) bool (behind the camera or not finite: a position that says nothing),
    behind (N,)
    bool (the depth test's verdict; None when ``cfg.occlusion`` has no depth test) and the
    round trip's miss (N,) in working pixels (None without the cycle test).
    ``canonical``: the points' (N, 3) canonical positions when already known (a query
    tracked to many frames is lifted and carried to the canonical space once)."""
    w, h = model.cam.width, model.cam.height
    if canonical is None:
        xy_dst, z = model.carry(t_src, xy, t_dst)
    else:
        xy_dst, z = model.lower(model.deform.from_canonical(canonical, t_dst))
    unusable = ~(torch.isfinite(xy_dst).all(1) & torch.isfinite(z)) | (z < cfg.min_depth)
    xy_dst = bound_positions(xy_dst, w, h, cfg.max_off_frame)
    off = outside(xy_dst, w, h) | unusable
    if cfg.occlusion == "none":
        return xy_dst, off, unusable, None, None
    d_dst = model.depth.sample(t_dst, xy_dst)
    behind = miss = None
    if "depth" in cfg.occlusion:
        behind = hidden_by_depth(z, d_dst, cfg)
    if "cycle" in cfg.occlusion:
        back, _ = model.lower(model.deform(model.lift(t_dst, xy_dst, d_dst), t_dst, t_src))
        miss = (back - xy).norm(dim=1)
    return xy_dst, off, unusable, behind, miss


def decide_occlusion(off: Tensor, behind: Tensor | None, miss: Tensor | None,
                     cfg: InferenceConfig, height: int) -> Tensor:
    """Occluded flags from ``occlusion_evidence`` (any shape, all alike) in frames ``height``
    rows high: off the image, or the configured combination of the depth test and the
    round trip's miss."""
    if cfg.occlusion == "none":
        return off
    thr = scaled_threshold(cfg.cycle_threshold_px, cfg.reference_height, height)
    cycle = miss > thr if miss is not None else None
    if behind is not None and cycle is not None:
        test = behind & cycle if "&" in cfg.occlusion else behind | cycle
    else:
        test = behind if behind is not None else cycle
    return off | test


def median_in_time(x: Tensor, frames: int) -> Tensor:
    """(Q, T) -> (Q, T): the running median over ``frames`` (odd) frames of each row, the
    ends repeated. One frame whose round trip misses among frames that do not is noise of
    the fit, while an occlusion lasts."""
    if frames <= 1:
        return x
    r = frames // 2
    padded = torch.cat([x[:, :1].expand(-1, r), x, x[:, -1:].expand(-1, r)], 1)
    return padded.unfold(1, frames, 1).median(dim=2).values


@torch.no_grad()
def map_and_test(model: TrackerModel, t_src: Tensor, xy: Tensor, t_dst: Tensor,
                 cfg: InferenceConfig, canonical: Tensor | None = None
                 ) -> tuple[Tensor, Tensor]:
    """Carry N points and decide visibility point by point (no smoothing in time).
    Returns xy (N, 2) and occluded (N,) bool."""
    xy_dst, off, _, behind, miss = occlusion_evidence(model, t_src, xy, t_dst, cfg,
                                                      canonical)
    return xy_dst, decide_occlusion(off, behind, miss, cfg, model.cam.height)


PROGRESS_CHUNKS = 10
"""Tracking shows its progress when it takes more than this many chunks of queries."""


@torch.no_grad()
def track(model: TrackerModel, queries: np.ndarray, cfg: InferenceConfig,
          log: Callable[[str], None] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Track (Q, 3) queries (t, x, y) in working pixels through all frames.

    Returns tracks (Q, T, 2) float32 (x, y) and occluded (Q, T) bool. At its own query frame
    a point is where it was asked for and visible. Every position is finite and within
    ``cfg.max_off_frame`` frames of the image; where the point is carried behind the camera
    (or to no finite position) it is occluded and holds its nearest usable position towards
    the query frame. Each query is lifted and carried to the canonical space once, then to
    every frame. ``log`` gets progress lines for many queries. The queries are checked
    here (``validate_queries``); ``carry_queries`` takes queries a caller has checked.
    """
    n, w, h = model.n_frames, model.cam.width, model.cam.height
    return carry_queries(model, validate_queries(queries, n, w, h), cfg, log)


@torch.no_grad()
def carry_queries(model: TrackerModel, q: np.ndarray, cfg: InferenceConfig,
                  log: Callable[[str], None] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``track`` of (Q, 3) queries (t, x, y) in working pixels that their caller checked
    once at its entry (``validate_queries``, as ``ompp.run.pipeline.run_tracker`` does in
    input pixels), so that a run checks them once."""
    n, h = model.n_frames, model.cam.height
    q = np.asarray(q, np.float64)
    device = model.depth.maps.device
    qt = torch.as_tensor(q[:, 0], device=device).long()
    qxy = torch.as_tensor(q[:, 1:], device=device).float()
    n_q = len(q)
    tracks = torch.zeros(n_q, n, 2, device=device)
    occ = torch.zeros(n_q, n, dtype=torch.bool, device=device)
    frames = torch.arange(n, device=device)
    per = max(1, cfg.batch_points // n)
    starts = range(0, n_q, per)
    bar = Progress(n_q, "track", log, unit="queries") \
        if log and len(starts) > PROGRESS_CHUNKS else None
    for a in starts:
        b = min(n_q, a + per)
        k = b - a
        t_src = qt[a:b].repeat_interleave(n)
        xy = qxy[a:b].repeat_interleave(n, dim=0)
        t_dst = frames.repeat(k)
        u = model.deform.to_canonical(model.lift(qt[a:b], qxy[a:b]), qt[a:b])
        xy_dst, off, unusable, behind, miss = occlusion_evidence(
            model, t_src, xy, t_dst, cfg, u.repeat_interleave(n, dim=0))
        if miss is not None:
            miss = median_in_time(miss.view(k, n), cfg.cycle_median_frames)
        occ[a:b] = decide_occlusion(off.view(k, n), None if behind is None else
                                    behind.view(k, n), miss, cfg, h)
        tracks[a:b] = hold_position(xy_dst.view(k, n, 2), unusable.view(k, n), qt[a:b])
        if bar is not None:
            bar.update(k)
    if bar is not None:
        bar.close()
    rows = torch.arange(n_q, device=device)
    tracks[rows, qt] = qxy
    occ[rows, qt] = False
    return tracks.cpu().numpy().astype(np.float32), occ.cpu().numpy()


def track_dense(model: TrackerModel, t: int, cfg: InferenceConfig, stride: int = 1
                ) -> tuple[np.ndarray, np.ndarray]:
    """Dense tracking of frame t. Returns tracks (h, w, T, 2) and occluded (h, w, T)."""
    w, h = model.cam.width, model.cam.height
    q = dense_queries(t, w, h, stride)
    tracks, occ = track(model, q, cfg)
    gh, gw = len(range(0, h, stride)), len(range(0, w, stride))
    return tracks.reshape(gh, gw, model.n_frames, 2), occ.reshape(gh, gw, model.n_frames)


@dataclass(frozen=True)
class Residuals:
    """Where a model misses its flow: N probe points (``sampler.residual_probe``) with the
    frame t (N,) and pixel xy (N, 2) they start from, and the miss px (N,) in working
    pixels of their carried position against the flow's target."""

    t: np.ndarray
    xy: np.ndarray
    px: np.ndarray

    def by_frame(self, n_frames: int) -> np.ndarray:
        """(T,) mean miss of each frame's probe points (NaN where a frame has none)."""
        total = np.bincount(self.t, self.px, minlength=n_frames)
        count = np.bincount(self.t, minlength=n_frames)
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


@torch.no_grad()
def flow_residuals(model: TrackerModel, probe, batch_points: int) -> Residuals:
    """The model's miss on each correspondence of ``probe`` (a ``sampler.Batch``)."""
    device = model.depth.maps.device
    miss = []
    for a in range(0, len(probe), batch_points):
        b = min(len(probe), a + batch_points)
        xy, _ = model.carry(probe.t_src[a:b].to(device), probe.xy_src[a:b].to(device),
                            probe.t_dst[a:b].to(device))
        miss.append((xy - probe.xy_dst[a:b].to(device)).norm(dim=1).cpu())
    px = torch.nan_to_num(torch.cat(miss), nan=float("inf")).numpy()
    return Residuals(probe.t_src.numpy(), probe.xy_src.numpy(), px)


@dataclass(frozen=True)
class Snapshot:
    """The model's state as a recording shows it during the fit, in working pixels.

    depth (T, h, w) the current depth maps; occlusion (gh, gw, T) bool, the predicted
    occlusion in every frame of a grid of the middle frame's points; tracks (Q, T, 2) and
    occluded (Q, T) of an even grid of frame 0's points; residuals: the flow misses of a
    fixed probe of points per frame (None without a probe)."""

    depth: np.ndarray
    occlusion: np.ndarray
    tracks: np.ndarray
    occluded: np.ndarray
    residuals: Residuals | None = None


@torch.no_grad()
def snapshot(model: TrackerModel, cfg: InferenceConfig, occlusion_cells: int,
             track_points: int, probe=None) -> Snapshot:
    """Track a ``occlusion_cells``-wide grid of the middle frame and about ``track_points``
    points of frame 0 through every frame, with the current depth maps; measure the flow
    residuals of ``probe`` (``sampler.residual_probe``) where given."""
    n = model.n_frames
    size = (model.cam.width, model.cam.height)
    grid = occlusion_grid(n, size, occlusion_cells)
    queries = grid_queries(0, size, track_points)
    tracks, occ = track(model, np.concatenate([grid, queries]), cfg)
    g = len(grid)
    gh, gw = occlusion_grid_shape(size, occlusion_cells)
    return Snapshot(model.depth.full().detach().cpu().numpy(), occ[:g].reshape(gh, gw, n),
                    tracks[g:], occ[g:], None if probe is None else
                    flow_residuals(model, probe, cfg.batch_points))
