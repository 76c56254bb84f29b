"""The appearance test of a correspondence that does not share the flows' errors: the
colour patch around a source pixel against the patch its flow carries to the other frame
(``patch_ncc_map``, dense, for the flow pools), or around a match's two ends
(``point_patch_ncc``, sparse, for the long-term matches).

On fast motion the consecutive flows are wrong in ways their cycle check passes, and every
composition of them (the chains, and the check of a direct flow against them) shares those
errors: at the annotated points of parkour 12-27% of the rows a chain confirms are wrong.
Appearance is evidence of another kind. Measured per row at the annotated points
(``benchmarks/accuracy/long_gap_provenance.py``, issue 40's note), a patch NCC of at least 0.7 left
3.6-4.0% of bmx-trees' long-gap rows wrong (12-20% before) and kept 93-96% of them; at
0.5 the SIFT matches at parkour's points went from 32.3% wrong to 4.5%, keeping 92% of all
matches (``benchmarks/accuracy/match_error_on_truth.py``).
"""

from __future__ import annotations

import cv2
import numpy as np

from data_prep.flow import pixel_grid, warp_sample

NCC_EPS = 1e-3
"""Added to each patch's norm (grey levels), so a flat patch correlates about 0."""


def patch_ncc_map(src: np.ndarray, dst: np.ndarray, flow: np.ndarray, radius: int
                  ) -> np.ndarray:
    """(H, W) float32 normalised cross-correlation in [-1, 1] between the (2 radius + 1)^2
    colour patch of (H, W, 3) uint8 frame ``src`` around each pixel and the same patch of
    ``dst`` warped back by the (H, W, 2) (dx, dy) ``flow`` (``dst`` read at pixel + flow),
    the three channels one vector: where the flow is right, the warped patch is the
    source's. Box filters, so it costs a few passes over the frame whatever the radius."""
    h, w = src.shape[:2]
    a = src.astype(np.float32)
    b = warp_sample(dst, pixel_grid(h, w) + flow).astype(np.float32)
    size = (2 * radius + 1, 2 * radius + 1)

    def mean(x):   # the patch mean over its pixels and channels
        m = cv2.boxFilter(x, -1, size, normalize=True, borderType=cv2.BORDER_REFLECT)
        # channels added one by one: numpy's reduction over a last axis of 3 is slow
        return (m[..., 0] + m[..., 1] + m[..., 2]) / 3

    ma, mb = mean(a), mean(b)
    n = float(size[0] * size[1] * a.shape[-1])
    s_ab = n * (mean(cv2.multiply(a, b)) - ma * mb)
    s_aa = np.maximum(n * (mean(cv2.multiply(a, a)) - ma * ma), 0.0)
    s_bb = np.maximum(n * (mean(cv2.multiply(b, b)) - mb * mb), 0.0)
    return (s_ab / ((np.sqrt(s_aa) + NCC_EPS) * (np.sqrt(s_bb) + NCC_EPS))).astype(np.float32)


def point_patch_ncc(frame_a: np.ndarray, frame_b: np.ndarray, xy_a: np.ndarray,
                    xy_b: np.ndarray, radius: int) -> np.ndarray:
    """(N,) normalised cross-correlation in [-1, 1] of the (2 radius + 1)^2 colour patch of
    (H, W, 3) uint8 ``frame_a`` around each (N, 2) (x, y) ``xy_a`` and the patch of
    ``frame_b`` around ``xy_b``, bilinear samples, the three channels one vector."""
    if len(xy_a) == 0:
        return np.zeros(0, np.float32)
    d = np.arange(-radius, radius + 1, dtype=np.float32)
    off = np.stack(np.meshgrid(d, d), axis=-1).reshape(-1, 2)

    def normed(img, xy):
        p = warp_sample(img.astype(np.float32), xy[:, None, :].astype(np.float32) + off[None]
                        ).reshape(len(xy), -1)
        p = p - p.mean(axis=-1, keepdims=True)
        return p / (np.linalg.norm(p, axis=-1, keepdims=True) + NCC_EPS)

    return (normed(frame_a, xy_a) * normed(frame_b, xy_b)).sum(-1).astype(np.float32)
