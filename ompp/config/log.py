"""What a run logs to a recording: ``LogConfig``."""

from __future__ import annotations

from dataclasses import dataclass

from data_prep.ranges import (COUNT_MAX, PIXELS_MAX, above, at_least,
                              check_fields)


@dataclass(frozen=True)
class LogConfig:
    """Rerun recordings (``ompp.viz.recording``); scalars are logged every step."""

    SECTION = "log"
    RANGES = dict(
        every=at_least(1, COUNT_MAX), track_points=at_least(0, 1_000_000),
        occlusion_grid=at_least(0, 10_000), residual_points=at_least(0, 1_000_000),
        residual_max_px=above(0.0, PIXELS_MAX), trail_frames=at_least(0, 100_000),
        final_tracks=at_least(0, COUNT_MAX), jpeg_quality=at_least(1, 100),
        max_side=at_least(16, PIXELS_MAX), depth_max_side=at_least(4, PIXELS_MAX),
        flush_seconds=at_least(0.0, 1e6))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)

    every: int = 100
    """Steps between snapshots of depth maps, occlusion and tracks (at least 1; the last
    step always has one). 0 is refused: a recording without snapshots would show no depth,
    occlusion or tracks; a run that wants no recording writes none (no ``--rrd``)."""
    track_points: int = 64
    """Query points (a grid on the first frame) whose tracks the snapshots show."""
    occlusion_grid: int = 32
    """Columns of the grid of middle-frame points whose predicted occlusion is logged."""
    residual_points: int = 256
    """Probe points per frame whose flow residual each snapshot logs (per frame as a bar
    chart, and as points coloured by their miss over the frames): where the fit fails."""
    residual_max_px: float = 16.0
    """Miss (pixels at ``REFERENCE_HEIGHT`` rows) drawn in the residual points' reddest
    colour; none is drawn green."""
    trail_frames: int = 8
    """Frames of track history drawn as a trail."""
    final_tracks: int = 200
    """At most this many of the final tracks are logged (evenly chosen)."""
    jpeg_quality: int = 75
    """JPEG quality of the logged frames."""
    max_side: int = 480
    """Images are logged at most this large (longer side, pixels); tracks are scaled alike."""
    depth_max_side: int = 128
    """Depth maps (prior and snapshots) are logged at most this large: 16-bit depth has no
    image compression in Rerun; at 128x72 a 32-frame snapshot is 0.59 MB before LZ4."""
    flush_seconds: float = 10.0
    """A file recording batches rows this long before writing a chunk."""
