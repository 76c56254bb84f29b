"""Pixel thresholds that hold at a reference frame height and scale with the frame.

The release's thresholds (cycle consistency 3 px, match spacing, flow reliability, ...) are
in pixels of 480-row frames; at another height they scale in proportion, so a setting means
the same on a 240-row proxy as on the full video.
"""

from __future__ import annotations

REFERENCE_HEIGHT = 480
"""Frame height (rows) at which the pixel thresholds of the configs are given."""


def scaled_threshold(threshold_px: float, reference_height: int, height: int) -> float:
    """A pixel threshold given at ``reference_height``, scaled to a frame of ``height``."""
    return threshold_px * height / reference_height
