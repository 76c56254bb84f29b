"""Tracks of a grid of points chained through a prepared scene's consecutive flows.

The chain is what the fit must never do worse than where it is right: each point follows
the consecutive flows forwards and backwards from its start frame, and is cut (not visible
from there on, in that direction) at the first link whose forward-backward check fails or
that leaves the frame. Such tracks span the whole video at Q x T cost, where the scene's
pools hold pairs only up to ``chain.max_gap`` frames apart; ``ompp.fit.supervision`` fits them
as correspondences of their own.
"""

from __future__ import annotations

import numpy as np

from data_prep.flow_walk import chain, scene_link


def start_frames(n_frames: int, every: int) -> list[int]:
    """Frames whose grid starts chains: 0, every, 2 * every, ... and the last frame."""
    if n_frames < 1 or every < 1:
        raise ValueError(f"expected n_frames >= 1 and every >= 1, found {n_frames}, {every}")
    frames = list(range(0, n_frames, every))
    if frames[-1] != n_frames - 1:
        frames.append(n_frames - 1)
    return frames


def grid_points(width: int, height: int, step: float) -> np.ndarray:
    """(N, 2) float32 (x, y) pixel positions of a grid ``step`` pixels apart, centred."""
    if step <= 0:
        raise ValueError(f"grid step: expected > 0 pixels, found {step}")
    xs = np.arange(step / 2, width - 0.5, step, dtype=np.float32)
    ys = np.arange(step / 2, height - 0.5, step, dtype=np.float32)
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx.ravel(), gy.ravel()], 1)


def chain_tracks(scene, step_px: float, every: int) -> tuple[np.ndarray, np.ndarray]:
    """Chain a grid (``step_px`` working pixels apart) from every ``every``-th frame of
    ``scene`` (``data_prep.scene.Scene``) through its consecutive flows and cycle masks
    (``data_prep.flow_walk.chain``).

    Returns xy (Q, T, 2) float32 (x, y) working pixels (0 where not visible) and visible
    (Q, T) bool: True from the start frame for as long as every link followed passed."""
    w, h = scene.size
    grid = grid_points(w, h, step_px)
    starts = start_frames(scene.n_frames, every)
    # every start frame's chains advance together, so each flow is read once per direction
    start_t = np.repeat(np.array(starts, np.int64), len(grid))
    start_xy = np.tile(grid, (len(starts), 1))
    return chain(start_t, start_xy, scene.n_frames, scene_link(scene.flow, scene.mask),
                 follow_lost=False)
