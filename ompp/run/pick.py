"""Ask a fitted model about one pixel: its path through every frame, its visibility, its
depth and the surface in front of it (``pick_point``): what the fitting notebook's pick
shows, in well under a second, and the same answer ``run_tracker`` gives for that query."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from data_prep.scene import Scene
from ompp.config import InferenceConfig
from ompp.run.pipeline import to_working, track_input
from ompp.tracking.inference import validate_queries


@dataclass(frozen=True)
class PointPath:
    """One pixel's path. ``query`` (t, x, y) and ``xy`` (T, 2) float32 (x, y) in input
    pixels; ``occluded`` (T,) bool; ``depth`` (T,) float32 the carried point's camera
    depth; ``surface`` (T,) float32 the optimised depth map where the point lands: the
    depth test hides the point where ``depth`` is beyond ``surface``."""

    query: tuple[int, float, float]
    xy: np.ndarray
    occluded: np.ndarray
    depth: np.ndarray
    surface: np.ndarray


@torch.no_grad()
def pick_point(model, scene: Scene, t: int, x: float, y: float, cfg: InferenceConfig
               ) -> PointPath:
    """The path of pixel (x, y) of frame ``t`` (input pixels) through every frame of the
    fitted ``model`` (``FitResult.model``) of ``scene``, tracked as ``run_tracker`` tracks
    a query (refined, with its confidence), with the depth the depth test reads."""
    query = np.array([[t, x, y]], np.float64)
    wi, hi = scene.input_size
    validate_queries(query, model.n_frames, wi, hi)
    tracks, occ, working, _ = track_input(model, scene, query, cfg)
    n = model.n_frames
    device = model.depth.maps.device
    t_dst = torch.arange(n, device=device)
    src = torch.as_tensor(to_working(query, scene)[:, 1:], dtype=torch.float32,
                          device=device).repeat(n, 1)
    _, z = model.carry(torch.full((n,), int(t), device=device), src, t_dst)
    surface = model.depth.sample(t_dst.float(), torch.as_tensor(working[0], device=device))
    return PointPath((int(t), float(x), float(y)), tracks[0], occ[0],
                     z.cpu().numpy().astype(np.float32),
                     surface.cpu().numpy().astype(np.float32))
