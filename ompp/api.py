"""The Python entry point: ``ompp.track(video, queries)`` -> ``Tracks``, as the command line's
``ompp track`` does it, for use in scripts and notebooks.

    import ompp
    out = ompp.track("clip.mp4", grid_size=10)           # a 10 x 10 grid on frame 0
    out = ompp.track(frames, [[0, 120.0, 64.0]])         # (T, H, W, 3) uint8, (t, x, y)
    out.tracks, out.occluded, out.queries                # (Q, T, 2), (Q, T), (Q, 3)
"""

from __future__ import annotations

import contextlib
import tempfile
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ompp.errors import OmppInputError


@dataclass(frozen=True)
class Tracks:
    """What a run gives: ``tracks`` (Q, T, 2) float32 (x, y) in input pixels, ``occluded``
    (Q, T) bool (True where not visible), ``queries`` (Q, 3) (t, x, y), and for dense
    tracking ``grid_shape`` (rows, columns): query ``r * columns + c`` is grid row r,
    column c. The ``.npz`` of ``ompp track`` holds the same arrays."""

    tracks: np.ndarray
    occluded: np.ndarray
    queries: np.ndarray
    grid_shape: tuple[int, int] | None = None

    def __post_init__(self):
        q, t = self.occluded.shape if self.occluded.ndim == 2 else (None, None)
        if (self.tracks.ndim != 3 or self.tracks.shape[2] != 2 or q is None
                or self.tracks.shape[:2] != (q, t) or self.queries.shape != (q, 3)):
            raise OmppInputError(f"tracks: expected tracks (Q, T, 2), occluded (Q, T) and "
                                 f"queries (Q, 3), found {self.tracks.shape}, "
                                 f"{self.occluded.shape} and {self.queries.shape}")

    @property
    def visible(self) -> np.ndarray:
        """(Q, T) bool, True where the point is visible."""
        return ~self.occluded

    @property
    def visibility(self) -> np.ndarray:
        """``visible`` under CoTracker's name."""
        return self.visible

    def to_cotracker(self):
        """CoTracker's output layout: ``(pred_tracks, pred_visibility)``, torch tensors of
        shape (1, T, Q, 2) float32 (x, y in input pixels) and (1, T, Q) bool."""
        import torch
        tracks = torch.from_numpy(np.ascontiguousarray(self.tracks.transpose(1, 0, 2)))
        vis = torch.from_numpy(np.ascontiguousarray(self.visible.T))
        return tracks.float()[None], vis[None]

    def __repr__(self) -> str:
        q, t = self.occluded.shape
        share = float(self.visible.mean()) if self.occluded.size else 0.0
        grid = ("" if self.grid_shape is None
                else f", grid {self.grid_shape[0]}x{self.grid_shape[1]}")
        return f"Tracks({q} queries x {t} frames, {share:.0%} visible{grid})"

    def save(self, path: str | Path) -> Path:
        """Write the ``.npz`` of ``ompp track`` (whole or not at all)."""
        from ompp.outputs import atomic_output
        extra = {} if self.grid_shape is None else dict(grid_shape=np.array(self.grid_shape))
        with atomic_output(path) as tmp:
            np.savez(tmp, tracks=self.tracks.astype(np.float32),
                     occluded=self.occluded.astype(bool), queries=np.asarray(self.queries),
                     **extra)
        return Path(path)

    @classmethod
    def load(cls, path: str | Path) -> "Tracks":
        """Read an ``.npz`` written by ``ompp track``, ``Tracks.save`` or any tracker that
        writes the same three arrays."""
        p = Path(path)
        try:
            with np.load(p) as z:
                missing = {"tracks", "occluded", "queries"} - set(z.files)
                if missing:
                    raise OmppInputError(f"tracks file {str(p)!r}: expected arrays tracks, "
                                         f"occluded and queries, found {sorted(z.files)}")
                gs = tuple(int(v) for v in z["grid_shape"]) if "grid_shape" in z.files else None
                return cls(np.asarray(z["tracks"], np.float32), np.asarray(z["occluded"], bool),
                           np.asarray(z["queries"], np.float64), gs)
        except OmppInputError:
            raise
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as e:
            # a cut-off or damaged .npz raises any of these
            raise OmppInputError(f"tracks file {str(p)!r} could not be read as .npz "
                                 f"({type(e).__name__}: {str(e)[:80]}): expected arrays "
                                 "tracks, occluded and queries") from None


def as_video(video) -> str | Path | np.ndarray:
    """A path (video file or frame folder) as it is; an array or torch tensor as (T, H, W, 3)
    uint8. Tensors and arrays may be channel-first (T, 3, H, W) and may carry a leading
    batch of one (CoTracker's (1, T, 3, H, W)); floats are read as 0-255 (CoTracker's
    convention), or as 0-1 when none exceeds 1."""
    if isinstance(video, (str, Path)):
        return video
    if type(video).__module__.startswith("torch"):
        video = video.detach().cpu().numpy()
    a = np.asarray(video)
    if a.ndim == 5 and a.shape[0] == 1:
        a = a[0]
    if a.ndim == 4 and a.shape[1] == 3 and a.shape[-1] != 3:
        a = a.transpose(0, 2, 3, 1)
    if a.ndim != 4 or a.shape[-1] != 3:
        raise OmppInputError(f"video: expected a path or frames (T, H, W, 3) / (T, 3, H, W), "
                             f"found shape {a.shape}")
    if a.dtype == np.uint8:
        return a
    if not np.issubdtype(a.dtype, np.number) or a.dtype == bool:
        raise OmppInputError(f"video: expected uint8 or float frames, found {a.dtype}")
    f = a.astype(np.float64)
    if not np.isfinite(f).all() or f.min() < 0 or f.max() > 255:
        raise OmppInputError(f"video: expected values in [0, 255], found [{np.nanmin(f):g}, "
                             f"{np.nanmax(f):g}]" + ("" if np.isfinite(f).all() else
                                                     " and non-finite values"))
    if f.max() <= 1:
        f = f * 255
    return np.round(f).astype(np.uint8)


def _queries(queries, grid_size, grid_frame, dense_frame, dense_stride, size_of):
    from ompp.pipeline import DenseQueries
    from ompp.queries import square_grid
    given = [queries is not None, grid_size is not None, dense_frame is not None]
    if sum(given) != 1:
        raise OmppInputError("track: expected exactly one of queries, grid_size or "
                             f"dense_frame, found {sum(given)}")
    if dense_frame is not None:
        return DenseQueries(int(dense_frame), int(dense_stride))
    if grid_size is not None:
        _, w, h = size_of()
        return square_grid(grid_size, w, h, grid_frame)
    if isinstance(queries, (str, Path)):
        from ompp.queries import load_queries
        if not Path(queries).exists():
            raise OmppInputError(f"queries {str(queries)[:60]!r}: expected rows (t, x, y) or "
                                 "the path of a .npy, .txt or .csv file of them; no such file")
        queries = load_queries(queries)   # the file a command line would take
    if type(queries).__module__.startswith("torch"):
        queries = queries.detach().cpu().numpy()
    try:
        q = np.asarray(queries, np.float64)
    except (TypeError, ValueError) as e:
        raise OmppInputError(f"queries: expected rows (t, x, y) of numbers, found "
                             f"{type(queries).__name__} ({e})") from None
    if q.ndim == 1 and q.size == 3:
        q = q[None]
    if q.ndim == 3 and q.shape[0] == 1:   # CoTracker's batch of one, (1, Q, 3)
        q = q[0]
    if q.ndim != 2 or q.shape[1] != 3:
        raise OmppInputError(f"queries: expected rows (t, x, y) of shape (Q, 3) or (1, Q, 3), "
                             f"found {q.shape}")
    return q


def track(video, queries=None, *, grid_size: int | None = None, grid_frame: int = 0,
          dense_frame: int | None = None, dense_stride: int = 1, preset: str = "cpu",
          config=None, work: str | Path | None = None, device: str = "auto",
          seed: int | None = None, progress: bool = True, rrd: str | Path | None = None,
          supervise: "Tracks | str | Path | None" = None,
          log: Callable[[str], None] | None = None) -> Tracks:
    """Fit the tracker to ``video`` and track points through every frame.

    video: a (T, H, W, 3) uint8 array, a torch tensor (see ``as_video``), a video file or a
        folder of frames.
    queries: (Q, 3) rows (t, x, y), t the zero-based frame, x, y input pixels (or the path
        of a .npy, .txt or .csv file of them, as ``ompp track --queries``); or instead
        ``grid_size=N`` (N x N points on frame ``grid_frame``, CoTracker's layout) or
        ``dense_frame=F`` (every ``dense_stride``-th pixel of frame F).
    preset / config: a named preset ("cpu", "paper", "tiny") or a ``TrackerConfig``.
    work: the folder of cached inputs and checkpoints; a rerun with the same folder reuses
        them (None: a temporary folder, removed afterwards).
    device: "auto", "cpu" or "cuda[:k]". seed: overrides the config's.
    progress: log each stage and the fit's progress (to ``log``, default print).
    rrd: also write a Rerun recording there.
    supervise: tracks of this video from another tracker (a ``Tracks`` or the ``.npz`` of
        one), fitted as extra correspondences (the paper's appendix C).
    """
    from data_prep.video import probe_video
    from ompp.config import TrackerConfig, with_seed
    from ompp.config import preset as named
    from ompp.device import resolve_device
    from ompp.pipeline import DenseQueries, run_tracker
    from ompp.progress import progress_mode
    from ompp.rerun_log import Recorder, recording_name
    cfg = config if config is not None else named(preset)
    if not isinstance(cfg, TrackerConfig):
        raise OmppInputError(f"config: expected an ompp.config.TrackerConfig, found "
                             f"{type(cfg).__name__}")
    cfg = with_seed(cfg, seed)
    if supervise is not None and not isinstance(supervise, Tracks):
        supervise = Tracks.load(supervise)
    source = as_video(video)
    q = _queries(queries, grid_size, grid_frame, dense_frame, dense_stride,
                 lambda: probe_video(source))
    say = (log or print) if progress else (lambda m: None)
    dev = resolve_device(device)
    recorder = None
    if rrd:
        recorder = Recorder.to_file(rrd, cfg.log)
        recorder.identify(recording_name(source, cfg), cfg)
    with contextlib.ExitStack() as stack:
        if not progress:
            stack.enter_context(progress_mode("off"))
        folder = Path(work) if work is not None else Path(
            stack.enter_context(tempfile.TemporaryDirectory(prefix="ompp-")))
        res = run_tracker(source, q, cfg, folder / "run" if work is None else folder,
                          device=dev, log=say, recorder=recorder, supervise=supervise)
    gs = None
    if isinstance(q, DenseQueries):
        gs = q.grid_shape(*res.scene.input_size)
    return Tracks(res.tracks, res.occluded, res.queries, gs)
