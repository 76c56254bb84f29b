"""The appearance test of a correspondence that does not share the flows' errors: the
colour patch around a source pixel against the patch its flow carries to the other frame.

On fast motion the consecutive flows are wrong in ways their cycle check passes, and every
composition of them (the chains, and the check of a direct flow against them) shares those
errors: at the annotated points of parkour 12-27% of the rows a chain confirms are wrong.
Appearance is evidence of another kind. Measured per row at the annotated points
(``benchmarks/long_gap_provenance.py``, issue 40's note), a patch NCC of at least 0.7 left
3.6-4.0% of bmx-trees' long-gap rows wrong (12-20% before) and kept 93-96% of them.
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

    def mean(x):
        return cv2.boxFilter(x, -1, size, normalize=True, borderType=cv2.BORDER_REFLECT)

    c = a.shape[-1]
    ma, mb = mean(a).mean(-1), mean(b).mean(-1)             # patch means over channels
    n = float(size[0] * size[1] * c)
    s_ab = n * (mean(a * b).mean(-1) - ma * mb)
    s_aa = np.maximum(n * (mean(a * a).mean(-1) - ma * ma), 0.0)
    s_bb = np.maximum(n * (mean(b * b).mean(-1) - mb * mb), 0.0)
    return (s_ab / ((np.sqrt(s_aa) + NCC_EPS) * (np.sqrt(s_bb) + NCC_EPS))).astype(np.float32)
