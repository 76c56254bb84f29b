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
