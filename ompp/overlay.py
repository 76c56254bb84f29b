"""Drawing tracks over frames (visible points filled, occluded ones hollow) and writing mp4."""

from __future__ import annotations

import cv2
import numpy as np
from matplotlib import colormaps


def track_colours(n: int) -> np.ndarray:
    """(n, 3) uint8 RGB, spread over a cyclic colour map."""
    cmap = colormaps["hsv"]
    return (np.array([cmap(k / max(n, 1))[:3] for k in range(n)]) * 255).astype(np.uint8)


def draw_tracks(frames: np.ndarray, tracks: np.ndarray, occluded: np.ndarray,
                trail: int = 6, radius: int = 3) -> np.ndarray:
    """frames (T, H, W, 3) uint8 RGB, tracks (Q, T, 2) (x, y) in their pixels, occluded (Q, T).
    Returns new frames with the last ``trail`` positions of each visible track drawn."""
    out = np.array(frames, copy=True)
    cols = track_colours(len(tracks))
    for t in range(len(out)):
        img = out[t]
        for q in range(len(tracks)):
            c = tuple(int(v) for v in cols[q])
            for s in range(max(0, t - trail), t):
                if not occluded[q, s] and not occluded[q, s + 1]:
                    p0 = tuple(int(round(v)) for v in tracks[q, s])
                    p1 = tuple(int(round(v)) for v in tracks[q, s + 1])
                    cv2.line(img, p0, p1, c, 1, cv2.LINE_AA)
            p = tuple(int(round(v)) for v in tracks[q, t])
            cv2.circle(img, p, radius, c, 1 if occluded[q, t] else -1, cv2.LINE_AA)
    return out


def flow_colours(flow: np.ndarray, max_px: float | None = None) -> np.ndarray:
    """(H, W, 2) flow (dx, dy) -> (H, W, 3) uint8 RGB in the usual colour wheel: hue is the
    direction, saturation the length relative to ``max_px`` (default: the largest length)."""
    mag = np.linalg.norm(flow, axis=-1)
    ang = np.arctan2(flow[..., 1], flow[..., 0])
    top = float(max_px if max_px else max(mag.max(), 1e-6))
    hsv = np.zeros(flow.shape[:2] + (3,), np.uint8)
    hsv[..., 0] = ((ang + np.pi) / (2 * np.pi) * 179).astype(np.uint8)
    hsv[..., 1] = np.clip(mag / top * 255, 0, 255).astype(np.uint8)
    hsv[..., 2] = 255
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
