"""Weight-free optical flow (OpenCV DIS) and the forward-backward cycle-consistency filter.

A flow field is (H, W, 2) float32 of (dx, dy): pixel (x, y) of frame i moves to
(x + dx, y + dy) in frame j.
"""

from __future__ import annotations

import functools
from typing import Callable

import cv2
import numpy as np

from data_prep.config import FlowConfig
from data_prep.match_filters import normalise
from ompp.common.errors import OmppInputError
from ompp.common.pixels import CENTRES, in_frame

DIS_PRESETS = {"ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
               "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
               "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}


def to_gray(frame: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (H, W) uint8."""
    return cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY)


DIS_MIN_SIDE = 12
"""OpenCV's DIS flow refuses frames with a side under this many pixels."""


def flow_size(width: int, height: int, min_height: int) -> tuple[int, int]:
    """(width, height) at which DIS estimates the flow of frames of that working size."""
    if not min_height or height >= min_height:
        return width, height
    s = min_height / height
    return int(round(width * s)), int(min_height)


def dis_flow(gray_a: np.ndarray, gray_b: np.ndarray, preset: str = "medium",
             min_height: int = 0, finest_scale: int | None = None) -> np.ndarray:
    """DIS flow from a to b (uint8 grayscale), (H, W, 2) float32 in pixels of a.

    Frames lower than ``min_height`` are upscaled to it for the estimate and the flow is
    scaled back: DIS matches patches of a fixed size in pixels, so on small frames a patch
    spans a large part of an object and blurs its motion boundary. ``finest_scale``
    overrides the preset's finest pyramid level (0: full resolution)."""
    dis = cv2.DISOpticalFlow_create(DIS_PRESETS[preset])
    if finest_scale is not None:
        dis.setFinestScale(int(finest_scale))
    h, w = gray_a.shape[:2]
    size = flow_size(w, h, min_height)
    if size == (w, h):
        return dis.calc(gray_a, gray_b, None)
    s = min_height / h
    up = [cv2.resize(g, size, interpolation=cv2.INTER_CUBIC) for g in (gray_a, gray_b)]
    flow = dis.calc(up[0], up[1], None)
    return (cv2.resize(flow, (w, h), interpolation=cv2.INTER_AREA) / s).astype(np.float32)


def flow_estimator(cfg: FlowConfig, device="cpu"
                   ) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The flow of ``cfg.method`` as a function of two (H, W, 3) uint8 RGB frames returning
    (H, W, 2) float32; a RAFT model is loaded once, here."""
    if cfg.method == "dis":
        return lambda a, b: dis_flow(to_gray(a), to_gray(b), cfg.dis_preset, cfg.min_height,
                                     cfg.dis_finest_scale)
    if cfg.method == "raft":
        from data_prep.raft_flow import load_raft, raft_flow
        model = load_raft(cfg.weights, cfg.raft_variant, device)
        return lambda a, b: raft_flow(model, a, b, cfg.raft_iterations)
    raise OmppInputError(f"flow method: expected dis or raft, got {cfg.method!r}")


def warp_sample(field: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Bilinearly sample an (H, W, C) field at float pixel positions xy (..., 2)."""
    mx = xy[..., 0].astype(np.float32)
    my = xy[..., 1].astype(np.float32)
    return cv2.remap(field, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


@functools.lru_cache(maxsize=4)
def pixel_grid(h: int, w: int) -> np.ndarray:
    """(H, W, 2) float32 pixel centres (x, y); read-only (one copy per size is kept, as the
    flow checks ask for it for every pair)."""
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    grid = np.stack([xs, ys], axis=-1)
    grid.setflags(write=False)
    return grid


def vector_length(v: np.ndarray) -> np.ndarray:
    """|v| of (..., 2) vectors as float32 (np.linalg.norm over a last axis of 2 is about
    ten times slower)."""
    return np.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1]).astype(np.float32)


def cycle_error(fwd: np.ndarray, bwd: np.ndarray) -> np.ndarray:
    """|fwd(p) + bwd(p + fwd(p))| per pixel of the source frame, (H, W) float32."""
    h, w = fwd.shape[:2]
    target = pixel_grid(h, w) + fwd
    back = warp_sample(bwd, target)
    return vector_length(fwd + back)


def inside(fwd: np.ndarray) -> np.ndarray:
    """(H, W) bool: the flow target lies among the pixel centres (``ompp.common.pixels``)."""
    h, w = fwd.shape[:2]
    return in_frame(pixel_grid(h, w) + fwd, w, h, CENTRES)


def cycle_mask(fwd: np.ndarray, bwd: np.ndarray, threshold_px: float) -> np.ndarray:
    """(H, W) bool: forward-backward consistent within ``threshold_px`` and inside the frame."""
    return (cycle_error(fwd, bwd) < threshold_px) & inside(fwd)


def colour_consistent(src: np.ndarray, dst: np.ndarray, pos: np.ndarray, threshold: float,
                      metric: str = "l2") -> np.ndarray:
    """(H, W) bool: the RGB difference (colours in [0, 1]) between each source pixel and the
    destination frame at its chained position is below ``threshold``: its L2 norm
    (``metric="l2"``, the release) or its mean absolute channel difference ("mean-abs").
    (H, W, 3) uint8 frames; the destination is interpolated in uint8 (half a level of
    rounding, far below any useful threshold, for half the time of a float copy)."""
    diff = cv2.absdiff(warp_sample(dst, pos), src)
    # channels added one by one: numpy's sum over a last axis of 3 is ten times slower
    if metric == "l2":
        d = diff.astype(np.int32)
        total = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]
        return total < (threshold * 255.0) ** 2
    if metric != "mean-abs":
        raise ValueError(f"expected metric 'l2' or 'mean-abs', got {metric!r}")
    total = diff[..., 0].astype(np.uint16) + diff[..., 1] + diff[..., 2]
    return total < threshold * 255.0 * 3


def double_cycle_error(fwd: np.ndarray, bwd: np.ndarray) -> np.ndarray:
    """(H, W) float32: for q = p + fwd(p), p' = q + bwd(q), q' = p' + fwd(p'), |q' - q|.

    Where p is hidden in the other frame, its flow lands on the occluder at q and the single
    cycle fails (q goes back to the occluder's own pixel p'); the double cycle still closes
    when q <-> p' is consistent, so q is a reliable position for p."""
    h, w = fwd.shape[:2]
    grid = pixel_grid(h, w)
    q = grid + fwd
    p2 = q + warp_sample(bwd, q)
    q2 = p2 + warp_sample(fwd, p2)
    return vector_length(q2 - q)


def occluded_reliable_mask(fwd: np.ndarray, bwd: np.ndarray, single_px: float,
                           double_px: float) -> np.ndarray:
    """(H, W) bool: "occluded but reliable" pixels (the release's, for gaps < 3): the single
    cycle fails by more than ``single_px``, the double cycle closes within ``double_px``,
    and the target is inside the frame."""
    return ((cycle_error(fwd, bwd) > single_px) & (double_cycle_error(fwd, bwd) < double_px)
            & inside(fwd))


def nearest_patch(xy: np.ndarray, map_size: tuple[int, int], frame_size: tuple[int, int]
                  ) -> np.ndarray:
    """Flat index of the nearest patch of a (w, h) feature map for pixels (..., 2) (x, y)
    of a (W, H) frame; positions off the frame are clamped to its edge."""
    (w, h), (fw, fh) = map_size, frame_size
    px = np.clip(np.floor((xy[..., 0] + 0.5) * w / fw), 0, w - 1).astype(np.int64)
    py = np.clip(np.floor((xy[..., 1] + 0.5) * h / fh), 0, h - 1).astype(np.int64)
    return py * w + px


def feature_cosine(feat_a: np.ndarray, feat_b: np.ndarray, xy_a: np.ndarray, xy_b: np.ndarray,
                   frame_size: tuple[int, int]) -> np.ndarray:
    """Cosine between the features of frame a at pixels ``xy_a`` (..., 2) and of frame b at
    ``xy_b`` (..., 2), each read at its nearest patch of the (h, w, C) maps.

    The patch-to-patch cosine table is (h w) x (h w), small for patch maps, so a whole frame
    of pixels costs one matrix product and a lookup."""
    fa = normalise(feat_a).reshape(-1, feat_a.shape[-1])
    fb = normalise(feat_b).reshape(-1, feat_b.shape[-1])
    table = fa @ fb.T
    ia = nearest_patch(xy_a, feat_a.shape[1::-1], frame_size)
    ib = nearest_patch(xy_b, feat_b.shape[1::-1], frame_size)
    return table[ia, ib]


def appearance_mask(fwd: np.ndarray, feat_a: np.ndarray, feat_b: np.ndarray, min_cos: float
                    ) -> np.ndarray:
    """(H, W) bool: a pixel's feature and its flow target's agree (cosine above ``min_cos``),
    the release's check for gaps of 3 frames and more."""
    h, w = fwd.shape[:2]
    grid = pixel_grid(h, w)
    return feature_cosine(feat_a, feat_b, grid, grid + fwd, (w, h)) > min_cos
