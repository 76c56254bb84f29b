"""``Tracks``: what a run gives, in the library's convention, with its ``.npz`` file."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ompp.common.checks import existing_path
from ompp.common.errors import OmppInputError


@dataclass(frozen=True)
class Tracks:
    """What a run gives: ``tracks`` (Q, T, 2) float32 (x, y) in input pixels, ``occluded``
    (Q, T) bool (True where not visible), ``queries`` (Q, 3) (t, x, y), for dense
    tracking ``grid_shape`` (rows, columns): query ``r * columns + c`` is grid row r,
    column c, and ``confidence`` (Q, T) float32 in [0, 1], the fit's own estimate that the
    position is right (``ompp.tracking.confidence``; None for tracks of a tracker that gives
    none). The ``.npz`` of ``ompp track`` holds the same arrays."""

    tracks: np.ndarray
    occluded: np.ndarray
    queries: np.ndarray
    grid_shape: tuple[int, int] | None = None
    confidence: np.ndarray | None = None

    def __post_init__(self):
        q, t = self.occluded.shape if self.occluded.ndim == 2 else (None, None)
        if (self.tracks.ndim != 3 or self.tracks.shape[2] != 2 or q is None
                or self.tracks.shape[:2] != (q, t) or self.queries.shape != (q, 3)):
            raise OmppInputError(f"tracks: expected tracks (Q, T, 2), occluded (Q, T) and "
                                 f"queries (Q, 3), found {self.tracks.shape}, "
                                 f"{self.occluded.shape} and {self.queries.shape}")
        c = self.confidence
        if c is not None and (np.shape(c) != (q, t) or not np.all(np.isfinite(c))
                              or np.any((np.asarray(c) < 0) | (np.asarray(c) > 1))):
            raise OmppInputError(f"tracks: expected confidence (Q, T) = ({q}, {t}) in [0, 1], "
                                 f"found shape {np.shape(c)}"
                                 + ("" if np.shape(c) != (q, t) else
                                    f" with values in [{np.min(c):g}, {np.max(c):g}]"))

    @property
    def visible(self) -> np.ndarray:
        """(Q, T) bool, True where the point is visible."""
        return ~self.occluded

    @property
    def visibility(self) -> np.ndarray:
        """``visible`` under CoTracker's name."""
        return self.visible

    def to_cotracker(self, confidence: bool = False):
        """CoTracker's output layout: ``(pred_tracks, pred_visibility)``, torch tensors of
        shape (1, T, Q, 2) float32 (x, y in input pixels) and (1, T, Q) bool; with
        ``confidence``, also ``pred_confidence`` (1, T, Q) float32 as CoTracker3 returns it
        (ones where these tracks have none)."""
        import torch
        tracks = torch.from_numpy(np.ascontiguousarray(self.tracks.transpose(1, 0, 2)))
        vis = torch.from_numpy(np.ascontiguousarray(self.visible.T))
        if not confidence:
            return tracks.float()[None], vis[None]
        conf = (np.ones(self.occluded.shape, np.float32) if self.confidence is None
                else np.asarray(self.confidence, np.float32))
        return tracks.float()[None], vis[None], torch.from_numpy(
            np.ascontiguousarray(conf.T))[None]

    def __repr__(self) -> str:
        q, t = self.occluded.shape
        share = float(self.visible.mean()) if self.occluded.size else 0.0
        grid = ("" if self.grid_shape is None
                else f", grid {self.grid_shape[0]}x{self.grid_shape[1]}")
        return f"Tracks({q} queries x {t} frames, {share:.0%} visible{grid})"

    def save(self, path: str | Path) -> Path:
        """Write the ``.npz`` of ``ompp track`` (whole or not at all). ``path`` is checked
        as ``ompp track --out`` checks it: a writable file path ending in ``.npz``."""
        from ompp.common.outputs import atomic_output, check_output
        p = check_output(path, "tracks file", ".npz")
        extra = {} if self.grid_shape is None else dict(grid_shape=np.array(self.grid_shape))
        if self.confidence is not None:
            extra["confidence"] = np.asarray(self.confidence, np.float16)
        with atomic_output(p) as tmp, open(tmp, "wb") as f:
            # a file object: given a name, numpy appends ".npz" to the temporary one
            np.savez(f, tracks=self.tracks.astype(np.float32),
                     occluded=self.occluded.astype(bool), queries=np.asarray(self.queries),
                     **extra)
        return p

    @classmethod
    def load(cls, path: str | Path) -> "Tracks":
        """Read an ``.npz`` written by ``ompp track``, ``Tracks.save`` or any tracker that
        writes the same three arrays."""
        p = existing_path(path, "tracks file", "file")
        try:
            with np.load(p) as z:
                missing = {"tracks", "occluded", "queries"} - set(z.files)
                if missing:
                    raise OmppInputError(f"tracks file {str(p)!r}: expected arrays tracks, "
                                         f"occluded and queries, found {sorted(z.files)}")
                gs = tuple(int(v) for v in z["grid_shape"]) if "grid_shape" in z.files else None
                conf = (np.asarray(z["confidence"], np.float32) if "confidence" in z.files
                        else None)
                return cls(np.asarray(z["tracks"], np.float32), np.asarray(z["occluded"], bool),
                           np.asarray(z["queries"], np.float64), gs, conf)
        except OmppInputError:
            raise
        except Exception as e:  # noqa: BLE001 - a damaged .npz raises many kinds
            raise OmppInputError(f"tracks file {str(p)!r} could not be read as .npz "
                                 f"({type(e).__name__}: {str(e)[:80]}): expected arrays "
                                 "tracks, occluded and queries") from None
