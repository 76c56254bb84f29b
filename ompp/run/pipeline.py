"""The whole tracker on one video: prepare, fit, track, convert back to input pixels."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from data_prep.prepare import check_working_size, prepare_scene
from data_prep.scene import Scene
from data_prep.video import probe_video
from ompp.common.checks import memory_need
from ompp.common.errors import OmppInputError
from ompp.common.indices import evenly_spaced
from ompp.common.options import RunOptions, legacy_options
from ompp.common.units import scaled_threshold
from ompp.config import InferenceConfig, TrackerConfig, occlusion_warning
from ompp.fit.recorder import NullRecorder
from ompp.fit.sampler import STEP_BYTES_PER_CORRESPONDENCE, max_batch
from ompp.fit.supervision import supervision_from_tracks
from ompp.fit.training import FitResult, fit
from ompp.run.environment import backend_settings
from ompp.run.workdir import work_folder
from ompp.tracking.confidence import confidence, flow_disagreements
from ompp.tracking.inference import carry_queries, validate_queries
from ompp.tracking.queries import dense_queries
from ompp.tracking.refine import refine_with_flow


@dataclass(frozen=True)
class DenseQueries:
    """Every ``stride``-th pixel of input frame ``frame`` as queries, row-major: dense
    tracking. Its queries are made once the input size is known."""

    frame: int
    stride: int = 1

    def grid_shape(self, width: int, height: int) -> tuple[int, int]:
        """(rows, columns) of the query grid on a ``width`` x ``height`` frame."""
        return len(range(0, height, self.stride)), len(range(0, width, self.stride))


@dataclass(frozen=True)
class Timings:
    """Seconds a run spent in each stage: preparing the scene, fitting, tracking."""

    prep: float
    fit: float
    track: float

    def __post_init__(self):
        for name in ("prep", "fit", "track"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"Timings.{name}: expected seconds >= 0, found {v!r}")

    @property
    def total(self) -> float:
        return self.prep + self.fit + self.track

    def as_dict(self) -> dict[str, float]:
        """{"prep", "fit", "track", "total"}: seconds, as the eval table's columns take them."""
        return dict(prep=self.prep, fit=self.fit, track=self.track, total=self.total)


@dataclass
class TrackResult:
    tracks: np.ndarray    # (Q, T, 2) float32, input pixels
    occluded: np.ndarray  # (Q, T) bool
    scene: Scene
    fit: FitResult
    seconds: Timings
    queries: np.ndarray   # (Q, 3) t, x, y in input pixels
    confidence: np.ndarray | None = None   # (Q, T) float32 in [0, 1]


def to_working(queries: np.ndarray, scene: Scene) -> np.ndarray:
    """Queries (t, x, y) in input pixels -> working pixels."""
    sx, sy = scene.to_input_scale
    q = np.array(queries, np.float64)
    q[:, 1] /= sx
    q[:, 2] /= sy
    return q


def to_input(tracks: np.ndarray, scene: Scene) -> np.ndarray:
    """Tracks (..., 2) in working pixels -> input pixels."""
    sx, sy = scene.to_input_scale
    return (tracks * np.array([sx, sy], np.float32)).astype(np.float32)


def track_input(model, scene: Scene, queries: np.ndarray, cfg: InferenceConfig,
                log: Callable[[str], None] | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Track (Q, 3) queries given in input pixels, checked by the caller
    (``validate_queries``: ``run_tracker`` at its start, ``pick_point``). Returns tracks
    in input pixels, occluded,
    the same tracks in working pixels (what the recorder draws over working frames) and
    the (Q, T) confidence (``ompp.tracking.confidence``), taken of the fitted positions once
    refined by the scene's flows (``ompp.tracking.refine``); a point whose confidence is
    below ``cfg.min_confidence`` is not visible."""
    q_work = to_working(queries, scene)
    working, occ = carry_queries(model, q_work, cfg, log=log)
    working = refine_tracks(working, occ, q_work, scene, cfg)
    conf = track_confidence(working, q_work, scene, cfg)
    q = np.asarray(queries)
    rows, qt = np.arange(len(q)), q[:, 0].astype(int)
    occ = occ | (conf < cfg.min_confidence)
    occ[rows, qt] = False
    tracks = to_input(working, scene)
    # the query frame keeps the exact query position (no round-off from the rescaling)
    tracks[rows, qt] = q[:, 1:]
    return tracks, occ, working, conf


def refine_tracks(working: np.ndarray, occ: np.ndarray, q_work: np.ndarray, scene: Scene,
                  cfg: InferenceConfig) -> np.ndarray:
    """(Q, T, 2) tracks refined by the scene's consecutive flows (``ompp.tracking.refine``),
    all in working pixels; the fitted ones where ``cfg.refine_decay`` is 0."""
    if cfg.refine_decay == 0:
        return working
    radius = scaled_threshold(cfg.refine_radius_px, cfg.reference_height, scene.size[1])
    return refine_with_flow(working, occ, q_work, scene, cfg.refine_decay, radius)


def track_confidence(working: np.ndarray, q_work: np.ndarray, scene: Scene,
                     cfg: InferenceConfig) -> np.ndarray:
    """(Q, T) confidence of (Q, T, 2) tracks of (Q, 3) queries, both in working pixels, from
    the scene's consecutive flows (``ompp.tracking.confidence``)."""
    chain_err, step_err = flow_disagreements(working, q_work, scene.flow, scene.mask)
    scale = scaled_threshold(cfg.confidence_px, cfg.reference_height, scene.size[1])
    return confidence(chain_err, step_err, scale)


def run_tracker(source, queries: np.ndarray | DenseQueries, cfg: TrackerConfig,
                work_dir: str | Path, options: RunOptions | None = None,
                **legacy) -> TrackResult:
    """Track (Q, 3) queries (t, x, y) in pixels of the input frames of ``source`` (a path or a
    (T, H, W, 3) uint8 array), or every pixel of one frame (``DenseQueries``); caches and
    checkpoints live in ``work_dir``. ``options`` (``RunOptions``): the device, the log,
    the recorder, the prepared inputs' folder, the truth, supervision and a sink for the
    tracks; the keyword arguments of earlier releases (``device=``, ``log=``, ...) still
    work, with a DeprecationWarning."""
    opts = legacy_options(options, legacy, "run_tracker")
    log, supervise = opts.log, opts.supervise
    cfg = backend_settings(cfg, log)
    batch = max_batch(cfg.train)
    memory_need(batch * STEP_BYTES_PER_CORRESPONDENCE,
                f"training batches of up to {batch:,} correspondences (train.pairs_per_batch x "
                "train.points_per_pair and the long-term pairs)")
    if not isinstance(queries, DenseQueries) or supervise is not None:
        # bad queries or supervision fail now, not after minutes of preparation
        n, wi, hi = probe_video(source)
        check_working_size(wi, hi, cfg.prep, "video" if isinstance(source, np.ndarray)
                           else repr(str(source)))
        if not isinstance(queries, DenseQueries):
            # the one check of the run's queries (dense ones are made inside the frame)
            validate_queries(queries, n, wi, hi)
        if supervise is not None:
            supervision_from_tracks(supervise.tracks, supervise.occluded, n, (wi, hi), (1, 1))
    with work_folder(work_dir, log):
        return _run_in_folder(source, queries, cfg, Path(work_dir), opts)


def _run_in_folder(source, queries, cfg: TrackerConfig, work: Path, opts: RunOptions
                   ) -> TrackResult:
    log, device, recorder, supervise = opts.log, opts.device, opts.recorder, opts.supervise
    scene_dir, sink, truth = opts.scene_dir, opts.sink, opts.truth
    if (warning := occlusion_warning(cfg)) is not None:
        log(warning)
    t0 = time.perf_counter()
    scene = prepare_scene(source, Path(scene_dir) if scene_dir else work / "scene", cfg.prep,
                          log, device=device,
                          fov_deg=cfg.camera.fov_deg)
    t1 = time.perf_counter()
    wi, hi = scene.input_size
    if isinstance(queries, DenseQueries):
        if not 0 <= queries.frame < scene.n_frames or queries.stride < 1:
            raise OmppInputError(f"dense tracking of frame {queries.frame} with stride "
                                 f"{queries.stride}: expected a frame in [0, "
                                 f"{scene.n_frames - 1}] and a stride of at least 1")
        queries = dense_queries(queries.frame, wi, hi, queries.stride)
    recorder = recorder or NullRecorder()
    recorder.prepared(scene, cfg.depth.map_scale, cfg.prep)
    sup = None
    if supervise is not None:
        sup = supervision_from_tracks(supervise.tracks, supervise.occluded, scene.n_frames,
                                      scene.input_size, scene.to_input_scale)
        log(f"[fit] supervision: {len(sup.xy)} tracks of another tracker, "
            f"{cfg.train.supervise_pairs} pairs per step at weight {cfg.loss.w_supervise:g}")
    result = fit(scene, cfg, work / "fit", opts.but(recorder=recorder), sup)
    t2 = time.perf_counter()
    if sink is None:
        tracks, occ, working, conf = track_input(result.model, scene, queries, cfg.inference,
                                                 log)
        recorder.tracks(working, occ, scene.size, final=True, confidence=conf)
    else:
        tracks = occ = conf = None
        _stream_tracks(result.model, scene, queries, cfg.inference,
                       opts.but(recorder=recorder))
    t3 = time.perf_counter()
    if truth is not None:
        sx, sy = scene.to_input_scale
        recorder.truth(np.asarray(truth[0], np.float32) / np.array([sx, sy], np.float32),
                       np.asarray(truth[1], bool), scene.size)
    if opts.close_recorder:
        recorder.close()
    seconds = Timings(prep=t1 - t0, fit=t2 - t1, track=t3 - t2)
    log(f"[track] {len(queries)} queries x {scene.n_frames} frames; prep {seconds.prep:.0f} s,"
        f" fit {seconds.fit:.0f} s, track {seconds.track:.1f} s")
    return TrackResult(tracks, occ, scene, result, seconds, np.asarray(queries), conf)


def _stream_tracks(model, scene: Scene, queries: np.ndarray, cfg: InferenceConfig,
                   opts: RunOptions) -> None:
    """Track ``queries`` ``cfg.stream_queries`` at a time into ``opts.sink``; the recorder
    gets an even sample of them (as many as it draws of final tracks)."""
    from ompp.common.progress import Progress
    sink, recorder, log = opts.sink, opts.recorder, opts.log
    n, per = len(queries), max(1, cfg.stream_queries)
    limit = getattr(getattr(recorder, "cfg", None), "final_tracks", 0)
    shown = evenly_spaced(n, limit) if limit else np.zeros(0, int)
    drawn_t, drawn_o, drawn_c = [], [], []
    with Progress(n, "track", log, "queries") as bar:
        for a in range(0, n, per):
            tracks, occ, working, conf = track_input(model, scene, queries[a:a + per], cfg)
            sink.add(tracks, occ, conf)
            pick = shown[(shown >= a) & (shown < a + per)] - a
            drawn_t.append(working[pick])
            drawn_o.append(occ[pick])
            drawn_c.append(conf[pick])
            bar.update(len(tracks))
    if len(shown):
        recorder.tracks(np.concatenate(drawn_t), np.concatenate(drawn_o), scene.size, final=True,
                        confidence=np.concatenate(drawn_c))
