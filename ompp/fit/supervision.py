"""Tracks from another tracker as supervision (the paper's appendix C, where CoTracker's
output fitted with ompp's own inputs reached delta_avg 80.0 on DAVIS).

The tracks come in ompp's own output format (``ompp.Tracks``: tracks (Q, T, 2) input
pixels, occluded (Q, T)); every pair of frames in which a track is visible in both is a
correspondence, drawn at fitting time (``CorrespondenceSampler``) rather than stored, so
that Q tracks over T frames cost Q x T points, not Q x T^2 pairs.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from data_prep.chain_tracks import chain_tracks
from ompp.common.errors import OmppInputError
from ompp.common.pixels import CENTRES, in_frame
from ompp.common.units import REFERENCE_HEIGHT, scaled_threshold


@dataclass(frozen=True)
class SupervisionTracks:
    """xy (Q, T, 2) float32 (x, y) in working pixels; visible (Q, T) bool."""

    xy: np.ndarray
    visible: np.ndarray

    def fingerprint(self) -> str:
        """Short hash of the tracks: a fit with other supervision is another fit."""
        h = hashlib.sha1(np.ascontiguousarray(self.xy, np.float32).tobytes())
        h.update(np.ascontiguousarray(self.visible).tobytes())
        return h.hexdigest()[:12]


def supervision_from_tracks(tracks: np.ndarray, occluded: np.ndarray, n_frames: int,
                            input_size: tuple[int, int], to_input_scale: tuple[float, float]
                            ) -> SupervisionTracks:
    """Tracks (Q, T, 2) in input pixels and occluded (Q, T) of a video of ``n_frames``
    frames of ``input_size`` (w, h) -> working-pixel supervision. Points that are not
    finite or lie off the frame count as not visible. Raises OmppInputError on shapes that
    do not fit the video, or when no track is visible in two frames."""
    t = np.asarray(tracks, np.float64)
    o = np.asarray(occluded, bool)
    if t.ndim != 3 or t.shape[2] != 2 or o.shape != t.shape[:2]:
        raise OmppInputError(f"supervision tracks: expected tracks (Q, T, 2) and occluded "
                             f"(Q, T), found {t.shape} and {o.shape}")
    if t.shape[1] != n_frames:
        raise OmppInputError(f"supervision tracks: expected {n_frames} frames (the video's), "
                             f"found {t.shape[1]}")
    w, h = input_size
    # among the pixel centres: the fit reads depth and flows at these points
    inside = np.isfinite(t).all(-1) & in_frame(t, w, h, CENTRES)
    visible = ~o & inside
    useful = visible.sum(1) >= 2
    if not useful.any():
        raise OmppInputError("supervision tracks: no track is visible in two frames, so "
                             "they give no correspondence")
    sx, sy = to_input_scale
    xy = np.where(inside[..., None], t, 0.0) / np.array([sx, sy])
    return SupervisionTracks(xy[useful].astype(np.float32), visible[useful])


def chain_supervision(scene, grid_px: float, every: int) -> SupervisionTracks | None:
    """The scene's chained flow (``data_prep.chain_tracks``) of a grid ``grid_px`` apart at
    ``REFERENCE_HEIGHT`` rows, from every ``every``-th frame, as supervision; None when no
    chain survives a single link."""
    xy, visible = chain_tracks(scene, scaled_threshold(grid_px, REFERENCE_HEIGHT,
                                                       scene.size[1]), every)
    useful = visible.sum(1) >= 2
    if not useful.any():
        return None
    return SupervisionTracks(xy[useful], visible[useful])


def merge(*parts: SupervisionTracks | None) -> SupervisionTracks | None:
    """One set of tracks from several (None where none is given)."""
    parts = [p for p in parts if p is not None]
    if len(parts) < 2:
        return parts[0] if parts else None
    return SupervisionTracks(np.concatenate([p.xy for p in parts]),
                             np.concatenate([p.visible for p in parts]))


def draw_supervised(sup: SupervisionTracks, lo: int, hi: int, m: int,
                    rng: np.random.Generator, tries: int = 20
                    ) -> tuple[int, np.ndarray, int, np.ndarray] | None:
    """A pair of distinct frames i, j in [lo, hi) and up to m tracks visible in both:
    (i, xy_i (m', 2), j, xy_j (m', 2)); None when ``tries`` draws found no such pair."""
    if hi - lo < 2:
        return None
    for _ in range(tries):
        i, j = (int(v) for v in rng.choice(np.arange(lo, hi), size=2, replace=False))
        rows = np.flatnonzero(sup.visible[:, i] & sup.visible[:, j])
        if len(rows):
            rows = rows[rng.choice(len(rows), size=min(m, len(rows)), replace=False)]
            return i, sup.xy[rows, i], j, sup.xy[rows, j]
    return None
