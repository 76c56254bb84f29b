"""The one rule for "inside the frame".

Pixels are (x, y) with pixel centres at integers: pixel (i, j) is the square
[i - 0.5, i + 0.5] x [j - 0.5, j + 0.5], so a W x H frame covers
[-0.5, W - 0.5] x [-0.5, H - 0.5]. A point is inside the frame when it lies on that area
(``in_frame``, margin 0): queries, tracks that leave the image, and outputs use it.

A stage that reads a sampled field (a flow, its check mask, a depth map) at a point needs
the point among the samples, that is within the pixel centres [0, W - 1] x [0, H - 1]:
it passes ``margin=CENTRES`` (half a pixel inside). The loss's padding is the release's,
measured from the centres (``ompp.fit.losses.outside_frame``). Every "inside" test of the
library is ``in_frame`` with one of these margins.
"""

from __future__ import annotations

CENTRES = -0.5
"""``in_frame``'s margin for the hull of the pixel centres, where sampled fields have
values: [0, W - 1] x [0, H - 1]."""


def in_frame(xy, width: int, height: int, margin: float = 0.0):
    """(...) bool of (..., 2) pixels (x, y), numpy or torch: the point lies on the W x H
    frame's area [-0.5, W - 0.5] x [-0.5, H - 0.5] widened by ``margin`` pixels on every
    side (narrowed when negative; ``CENTRES`` gives the pixel centres' hull)."""
    lo = -0.5 - margin
    x, y = xy[..., 0], xy[..., 1]
    return (x >= lo) & (x <= width - 0.5 + margin) & (y >= lo) & (y <= height - 0.5 + margin)
