"""``Recorder``: a run logged to a Rerun recording, the one place that writes them
(rerun-sdk, pinned in pyproject.toml)."""

from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path

import numpy as np
import torch

from typing import TYPE_CHECKING

from ompp.common.errors import OmppInputError
from ompp.common.indices import evenly_spaced
from ompp.common.units import REFERENCE_HEIGHT, scaled_threshold
from ompp.config import LogConfig
from ompp.fit.records import StepRecord
from ompp.viz.recording.blueprint import default_blueprint
from ompp.viz.recording.entities import (
    APP_ID, ITERATION, FRAME, LOSS, LOG_LOSS, LR, GRAD_NORM, CORRESPONDENCES, RGB, TRACKS,
    TRAILS, FINAL_TRACKS, FINAL_TRAILS, FINAL_CONFIDENCE, DEPTH, DEPTH_PRIOR, OCCLUSION,
    MATCHES, FLOW, QUERIES,
    TRUTH, RESIDUALS, RESIDUAL_BY_FRAME, CONFIG, COMMAND, METRICS, VISIBLE_RGB, OCCLUDED_RGB,
    TRUTH_RGB, QUERY_RGB)

if TYPE_CHECKING:
    from ompp.tracking.inference import Snapshot


def _scale(size: tuple[int, int], max_side: int) -> float:
    w, h = size
    return min(1.0, max_side / max(w, h))


def _shrink(img: np.ndarray, max_side: int, interpolation: int) -> np.ndarray:
    """An (H, W, ...) image scaled down (never up) so its longer side is at most
    ``max_side``; the size rule that ``_scale`` gives track coordinates."""
    import cv2
    h, w = img.shape[:2]
    s = _scale((w, h), max_side)
    return img if s == 1.0 else cv2.resize(img, (round(w * s), round(h * s)),
                                           interpolation=interpolation)


def partial_path(path: str | Path) -> Path:
    """Where a recording for ``path`` is written until it is closed: ``NAME.partial.rrd``
    beside it. A killed run leaves that file, readable up to its last flush, and the
    previous ``NAME.rrd`` untouched; closing renames it over ``path``."""
    p = Path(path)
    stem = p.stem
    if len(os.fsencode(stem)) > PARTIAL_STEM_BYTES:
        # a legal long name must not give an illegal partial one
        stem = stem[:PARTIAL_STEM_BYTES // 4] + "-" + hashlib.sha1(p.name.encode()).hexdigest()[:8]
    return p.with_name(stem + ".partial.rrd")


PARTIAL_STEM_BYTES = 200
"""Longest stem kept whole in a partial recording's name (file names hold 255 bytes)."""


def _file_stream(path: str | Path, cfg: LogConfig, blueprint):
    """A stream writing to ``partial_path(path)`` with ``blueprint`` (or none) as default."""
    from ompp.common.outputs import check_output
    rr = _rerun()
    path = check_output(path, "recording path", ".rrd")
    path.parent.mkdir(parents=True, exist_ok=True)
    path = partial_path(path)
    # a file has no viewer waiting: batch rows for seconds, not the default 200 ms, so
    # that per-step scalars share chunks (one chunk per row costs ~2 KB a scalar)
    stream = rr.RecordingStream(APP_ID, batcher_config=rr.ChunkBatcherConfig(
        flush_tick=cfg.flush_seconds))
    stream.set_sinks(rr.FileSink(str(path)), default_blueprint=blueprint)
    return stream


class Recorder:
    """Logs a run to an explicit ``rerun.RecordingStream``.

    Build one with ``Recorder.to_file(path)`` (a ``.rrd``), or ``Recorder(stream, cfg)`` for a
    stream with sinks of your own (the notebooks send to a file and the live viewer)."""

    enabled = True

    def __init__(self, stream, cfg: LogConfig = LogConfig()):
        self.rr = _rerun()
        self.stream = stream
        self.cfg = cfg
        self.viewer = None  # the live notebook viewer of ``to_file_and_viewer``
        self.path: Path | None = None  # the .rrd a file recorder is renamed to on closing
        # class names and colours of the masks, on their parents (static, a few bytes)
        for parent, names, colours in ((OCCLUSION.rsplit("/", 1)[0], ("visible", "occluded"),
                                        (VISIBLE_RGB, OCCLUDED_RGB)),
                                       (FLOW, ("inconsistent", "consistent"),
                                        (OCCLUDED_RGB, VISIBLE_RGB))):
            stream.log(parent, self.rr.AnnotationContext(
                [(k, names[k], colours[k]) for k in (0, 1)]), static=True)

    @staticmethod
    def to_file(path: str | Path, cfg: LogConfig = LogConfig(), blueprint: bool = True,
                close_at_exit: bool = False) -> "Recorder":
        """A recorder writing the ``.rrd`` at ``path`` (``partial_path(path)`` until closed).
        ``close_at_exit``: also close it when the interpreter exits (a notebook's kernel
        shutting down), for a recording that stays open while a reader plays with sliders."""
        rec = Recorder(_file_stream(path, cfg, default_blueprint() if blueprint else None),
                       cfg)
        rec.path = Path(path)
        if close_at_exit:
            import atexit
            atexit.register(rec.close)
        return rec

    @staticmethod
    def to_file_and_viewer(path: str | Path, cfg: LogConfig = LogConfig(),
                           width: int | str | None = None, height: int | None = None,
                           blueprint="fit") -> "Recorder":
        """A recorder for a notebook: everything goes to the ``.rrd`` at ``path`` and to a
        live notebook viewer, ``recorder.viewer`` (show it with ``display(recorder.viewer)``).
        ``blueprint``: ``"fit"`` for the fitting layout, None for Rerun's own, or a
        ``rerun.blueprint.Blueprint``.

        The notebook viewer installs a callback sink, which *replaces* a stream's sinks, so
        one stream cannot feed both: two streams of the same recording id are written alike.
        The viewer's page assets are served from the installed package
        (``RERUN_NOTEBOOK_ASSET=serve-local`` unless set), so it works offline."""
        os.environ.setdefault("RERUN_NOTEBOOK_ASSET", "serve-local")
        rr = _rerun()
        try:
            import rerun.notebook as rrn
            if not rrn.HAS_NOTEBOOK:
                raise ImportError("rerun-notebook or ipywidgets is missing")
        except ImportError as e:
            raise OmppInputError("the notebook viewer needs rerun-notebook and ipywidgets "
                                 "(pip install -e '.[notebooks]'): " + str(e)) from e
        if isinstance(blueprint, str) and blueprint == "fit":
            blueprint = default_blueprint()
        to_file = _file_stream(path, cfg, blueprint)
        live = rr.RecordingStream(APP_ID, recording_id=to_file.get_recording_id())
        viewer = rrn.Viewer(recording=live, blueprint=blueprint, width=width, height=height)
        rec = Recorder(Tee(to_file, live), cfg)
        rec.viewer = viewer
        rec.path = Path(path)
        return rec

    # ---- identity --------------------------------------------------------------------
    def identify(self, name: str, config=None, command: str | list[str] | None = None
                 ) -> None:
        """Say what this recording is, so that the viewer's recording list tells runs apart:
        its ``name`` (for example ``blackswan · cpu · seed 1234``), the full
        ``TrackerConfig`` as a text document (``run/config``, lines ``section.field =
        value``) and the command line (``run/command``), also as recording properties."""
        rr = self.rr
        self.stream.send_recording_name(name)
        props = dict(name=name)
        if config is not None:
            props.update(preset=config.name, seed=int(config.train.seed))
            self.stream.log(CONFIG, rr.TextDocument(
                f"```\n{config.as_text()}```", media_type=rr.MediaType.MARKDOWN), static=True)
        if command is not None:
            text = command if isinstance(command, str) else " ".join(command)
            props["command"] = text
            self.stream.log(COMMAND, rr.TextDocument(text), static=True)
        self.stream.send_property("run", rr.AnyValues(**props))

    def metrics(self, values: dict[str, float], title: str = "metrics") -> None:
        """Final scores (``{"AJ": 61.2, ...}``) as a table (``run/metrics``) and properties."""
        rr = self.rr
        rows = [(k, float(v)) for k, v in values.items() if isinstance(v, (int, float))]
        table = "| metric | value |\n|---|---|\n" + "".join(
            f"| {k} | {v:.2f} |\n" for k, v in rows)
        self.stream.log(METRICS, rr.TextDocument(f"## {title}\n\n{table}",
                                                 media_type=rr.MediaType.MARKDOWN), static=True)
        self.stream.send_property(title, rr.AnyValues(**{k: v for k, v in rows}))

    def close(self) -> None:
        """Flush and close the sinks: a file gets its footer (chunk index) only when closed,
        and then takes its final name. Closing again does nothing."""
        if getattr(self, "_closed", False):
            return
        self._closed = True
        self.stream.flush()
        self.stream.disconnect()
        if self.path is not None and partial_path(self.path).exists():
            os.replace(partial_path(self.path), self.path)

    # ---- time ------------------------------------------------------------------------
    def _at(self, iteration: int | None = None, frame: int | None = None,
            timeline: str = ITERATION) -> None:
        s = self.stream
        s.reset_time()
        if iteration is not None:
            s.set_time(timeline, sequence=int(iteration))
        if frame is not None:
            s.set_time(FRAME, sequence=int(frame))

    # ---- anything (the notebooks' own views) -----------------------------------------
    def image(self, path: str, img: np.ndarray, frame: int | None = None,
              iteration: int | None = None, timeline: str = ITERATION) -> None:
        """(H, W, 3) uint8 RGB as JPEG, (H, W) bool/integer as a segmentation (classes),
        (H, W) float as a depth image in millimetres of its units; ``iteration`` counts on
        ``timeline`` (a notebook's sliders use a ``setting`` timeline of their own)."""
        rr = self.rr
        img = np.asarray(img)
        self._at(iteration, frame, timeline)
        if img.ndim == 3:
            self.stream.log(path, rr.Image(img).compress(jpeg_quality=self.cfg.jpeg_quality))
        elif img.dtype == bool or np.issubdtype(img.dtype, np.integer):
            self.stream.log(path, rr.SegmentationImage(img.astype(np.uint8)))
        else:
            self._depth(path, img[None], iteration, first_frame=frame)

    def points(self, path: str, xy: np.ndarray, colors=None, radii: float = 1.5,
               frame: int | None = None, iteration: int | None = None) -> None:
        """(N, 2) pixel points or (N, 3) 3-D points."""
        rr = self.rr
        xy = np.asarray(xy, np.float32)
        self._at(iteration, frame)
        kind = rr.Points2D if xy.shape[1] == 2 else rr.Points3D
        self.stream.log(path, kind(xy, colors=colors, radii=radii))

    def lines(self, path: str, strips: np.ndarray, colors=None, radii: float = 0.5,
              frame: int | None = None, iteration: int | None = None) -> None:
        """(N, K, 2) or (N, K, 3) line strips."""
        rr = self.rr
        strips = np.asarray(strips, np.float32)
        self._at(iteration, frame)
        kind = rr.LineStrips2D if strips.shape[-1] == 2 else rr.LineStrips3D
        self.stream.log(path, kind(strips, colors=colors, radii=radii))

    def series(self, path: str, values, timeline: str = FRAME, start: int = 0) -> None:
        """One scalar per step of ``timeline`` (``frame`` or ``iteration``), from ``start``."""
        rr = self.rr
        for k, v in enumerate(np.asarray(values, np.float64).ravel()):
            self.stream.reset_time()
            self.stream.set_time(timeline, sequence=start + k)
            if math.isfinite(v):
                self.stream.log(path, rr.Scalars(float(v)))

    # ---- inputs ----------------------------------------------------------------------
    def prepared(self, scene, map_scale: float, prep=None) -> None:
        """Everything preparation made: frames, depth prior (at ``map_scale``), flows, and
        long-term matches (after each filter, given the ``PrepConfig`` it was made with)."""
        self.frames(scene.frames())
        self.depth_prior(scene.depth(), map_scale)
        self.flows(scene)
        self.matches(scene, prep)

    def frames(self, frames: np.ndarray) -> None:
        """(T, H, W, 3) uint8 RGB working frames, JPEG, on the frame timeline."""
        import cv2
        rr = self.rr
        for t in range(frames.shape[0]):
            img = _shrink(np.asarray(frames[t]), self.cfg.max_side, cv2.INTER_AREA)
            # iteration 0 as well: on the iteration timeline the frame view is not empty
            self._at(iteration=0, frame=t)
            self.stream.log(RGB, rr.Image(img).compress(jpeg_quality=self.cfg.jpeg_quality))

    def depth_prior(self, prior: np.ndarray, map_scale: float) -> None:
        """(T, H, W) prior depth, brought to the optimised maps' resolution (``map_scale``
        of the frame) so the two sit side by side, on the frame timeline."""
        from ompp.model.depth_maps import downsample
        self._depth(DEPTH_PRIOR, downsample(torch.as_tensor(np.asarray(prior)).float(),
                                            map_scale), iteration=0)

    def _depth(self, path: str, depth, iteration: int | None, first_frame: int | None = 0
               ) -> None:
        """(T, h, w) depth as 16-bit millimetres of its units, at most ``depth_max_side``,
        at frames ``first_frame + t`` (None: a single map off the frame timeline)."""
        import cv2
        d = depth.detach().cpu().numpy() if isinstance(depth, torch.Tensor) else np.asarray(depth)
        for t in range(d.shape[0]):
            m = _shrink(d[t], self.cfg.depth_max_side, cv2.INTER_AREA)
            mm = np.clip(np.round(m * 1000.0), 0, 65535).astype(np.uint16)
            self._at(iteration, None if first_frame is None else first_frame + t)
            self.stream.log(path, self.rr.DepthImage(mm, meter=1000.0))

    # ---- fitting ---------------------------------------------------------------------
    def replay_history(self, history: list[StepRecord]) -> None:
        """The per-step scalars of a fit resumed from a checkpoint, so that the recording of
        a rerun shows the whole fit, not only its last steps."""
        for record in history:
            self.fit_step(record)

    def fit_step(self, record: StepRecord) -> None:
        """Scalars of one step: each loss term (and its log10, which the default view plots:
        the first steps' spike would flatten a linear plot), learning rates, gradient norms
        and correspondence counts, at ``record.step`` on the iteration timeline."""
        rr = self.rr
        self._at(iteration=record.step)
        for group, values in ((LOSS, record.losses), (LR, record.lrs),
                              (GRAD_NORM, record.grad_norms)):
            for k, v in values.items():
                if math.isfinite(v):
                    self.stream.log(f"{group}/{k}", rr.Scalars(float(v)))
                    if group == LOSS and v > 0:
                        self.stream.log(f"{LOG_LOSS}/{k}", rr.Scalars(math.log10(v)))
        self.stream.log(f"{CORRESPONDENCES}/flow", rr.Scalars(float(record.n_flow)))
        self.stream.log(f"{CORRESPONDENCES}/longterm", rr.Scalars(float(record.n_longterm)))

    def snapshot_due(self, step: int, last: bool = False) -> bool:
        return self.cfg.every > 0 and (last or step % self.cfg.every == 0)

    def snapshot_model(self, step: int, model, inference, probe=None) -> None:
        """Track ``cfg.occlusion_grid`` and ``cfg.track_points`` with ``model`` (a
        ``TrackerModel``) under ``inference`` (an ``InferenceConfig``), and the flow probe
        ``probe`` if given, and log the result as ``snapshot`` does."""
        from ompp.tracking.inference import snapshot
        snap = snapshot(model, inference, self.cfg.occlusion_grid, self.cfg.track_points, probe)
        self.snapshot(step, snap, (model.cam.width, model.cam.height))

    def snapshot(self, step: int, snap: Snapshot, size: tuple[int, int]) -> None:
        """A ``Snapshot`` of the model at ``step`` (made by ``ompp.tracking.inference.snapshot``
        with
        ``cfg.occlusion_grid`` and ``cfg.track_points``) on a ``size`` (w, h) frame: depth
        maps, the occlusion grid per frame, and the grid's tracks."""
        self._depth(DEPTH, snap.depth, iteration=step)
        for t in range(snap.occlusion.shape[2]):
            self._at(step, t)
            self.stream.log(OCCLUSION, self.rr.SegmentationImage(
                snap.occlusion[:, :, t].astype(np.uint8)))
        self.tracks(snap.tracks, snap.occluded, size, iteration=step)
        if snap.residuals is not None:
            self.residuals(step, snap.residuals, size, snap.depth.shape[0])

    def residuals(self, step: int, res, size: tuple[int, int], n_frames: int) -> None:
        """Flow residuals (``ompp.tracking.inference.Residuals``) at ``step``: each frame's mean
        miss
        as a bar chart (``RESIDUAL_BY_FRAME``, bar t = frame t) and the probe points over
        each frame coloured from green (no miss) to red (``cfg.residual_max_px`` or more)."""
        rr = self.rr
        self._at(iteration=step)
        by_frame = res.by_frame(n_frames)
        self.stream.log(RESIDUAL_BY_FRAME, rr.BarChart(np.nan_to_num(by_frame, nan=0.0)))
        worst = scaled_threshold(self.cfg.residual_max_px, REFERENCE_HEIGHT, size[1])
        a = np.clip(res.px / worst, 0, 1)[:, None]
        cols = ((1 - a) * np.array(VISIBLE_RGB) + a * np.array(OCCLUDED_RGB)).astype(np.uint8)
        s = _scale(size, self.cfg.max_side)
        for t in range(n_frames):
            self._at(step, t)
            on = res.t == t
            self.stream.log(RESIDUALS, rr.Points2D(res.xy[on] * s, colors=cols[on],
                                                   radii=1.5))

    def tracks(self, tracks: np.ndarray, occluded: np.ndarray, size: tuple[int, int],
               iteration: int | None = None, final: bool = False,
               confidence: np.ndarray | None = None) -> None:
        """(Q, T, 2) working-pixel tracks and (Q, T) occlusion as points over the frames
        (green visible, red occluded) with trails of the last ``cfg.trail_frames`` frames;
        ``final`` ones go to ``FINAL_TRACKS`` on the frame timeline alone, and their (Q, T)
        ``confidence`` where given to ``FINAL_CONFIDENCE`` (the overlay's colours)."""
        points, trails = (FINAL_TRACKS, FINAL_TRAILS) if final else (TRACKS, TRAILS)
        if final:
            keep = evenly_spaced(len(tracks), self.cfg.final_tracks)
            tracks, occluded = tracks[keep], occluded[keep]
            if confidence is not None:
                self._confidence(tracks, confidence[keep], size)
        rr = self.rr
        s = _scale(size, self.cfg.max_side)
        vis = np.array(VISIBLE_RGB, np.uint8)
        hid = np.array(OCCLUDED_RGB, np.uint8)
        for t in range(tracks.shape[1]):
            self._at(iteration, t)
            xy = tracks[:, t] * s
            cols = np.where(occluded[:, t, None], hid, vis)
            self.stream.log(points, rr.Points2D(xy, colors=cols, radii=2.0))
            lo = max(0, t - self.cfg.trail_frames)
            if t > lo:
                self.stream.log(trails, rr.LineStrips2D(tracks[:, lo:t + 1] * s, colors=cols,
                                                        radii=0.7))

    def _confidence(self, tracks: np.ndarray, confidence: np.ndarray,
                    size: tuple[int, int]) -> None:
        from ompp.viz.overlay import confidence_colours
        s = _scale(size, self.cfg.max_side)
        for t in range(tracks.shape[1]):
            self._at(None, t)
            self.stream.log(FINAL_CONFIDENCE, self.rr.Points2D(
                tracks[:, t] * s, colors=confidence_colours(confidence[:, t]), radii=3.0))

    def queries(self, queries: np.ndarray, size: tuple[int, int]) -> None:
        """(Q, 3) queries (t, x, y) in pixels of ``size`` (w, h) frames, each drawn on its own
        frame of the frame timeline (yellow), over the frames as ``frames`` logs them."""
        q = np.asarray(queries, np.float64)
        s = _scale(size, self.cfg.max_side)
        for t in np.unique(q[:, 0].astype(int)):
            self._at(None, int(t))
            self.stream.log(QUERIES, self.rr.Points2D(q[q[:, 0] == t, 1:] * s,
                                                     colors=QUERY_RGB, radii=3.0))

    def truth(self, tracks: np.ndarray, occluded: np.ndarray, size: tuple[int, int]) -> None:
        """Ground-truth (Q, T, 2) working-pixel tracks beside the final ones (cyan, where
        visible), on the frame timeline."""
        keep = evenly_spaced(len(tracks), self.cfg.final_tracks)
        tracks, occluded = tracks[keep], occluded[keep]
        s = _scale(size, self.cfg.max_side)
        for t in range(tracks.shape[1]):
            self._at(None, t)
            xy = tracks[~occluded[:, t], t] * s
            self.stream.log(TRUTH, self.rr.Points2D(xy, colors=TRUTH_RGB, radii=2.5))

    # ---- preparation -----------------------------------------------------------------
    def matches(self, scene, prep=None, max_pairs: int = 4,
                pairs: list[tuple[int, int]] | None = None) -> None:
        """Long-term matches of frame pairs (``pairs``, else ``max_pairs`` evenly chosen
        matched pairs), drawn on their frames: one image (``prep/matches/frames``) with a row
        per pair, frame i left and frame j right, and a line between the two ends of each
        match. Green: those the fit uses (``<pair>/kept``); for a feature-map matcher
        (DINOv2, dense SIFT) given the scene's ``prep`` config, also those each filter of the
        chain removed, in that filter's colour (``<pair>/removed/<k>_<filter>``)."""
        import cv2

        from data_prep.match_filters import removals
        from data_prep.prepare import match_stages
        from ompp.viz.overlay import removed_colour
        m = scene.matches()
        if len(m.pairs) == 0 and pairs is None:
            return
        s = _scale(scene.size, self.cfg.max_side)
        index = {(int(a), int(b)): k for k, (a, b) in enumerate(m.pairs)}
        if pairs is None:
            pairs = [tuple(int(v) for v in m.pairs[k]) for k in
                     np.linspace(0, len(m.pairs) - 1, min(max_pairs, len(m.pairs))).astype(int)]
        frames = scene.frames()
        rows = [np.concatenate([_shrink(np.asarray(frames[f]), self.cfg.max_side,
                                        cv2.INTER_AREA) for f in (i, j)], axis=1)
                for i, j in pairs]
        self._at()
        self.stream.log(f"{MATCHES}/frames", self.rr.Image(np.concatenate(rows)).compress(
            jpeg_quality=self.cfg.jpeg_quality))
        for k, (i, j) in enumerate(pairs):
            base = f"{MATCHES}/{i:03d}_{j:03d}"
            h, w2 = rows[k].shape[:2]
            shift = (w2 // 2, k * h)
            stages = match_stages(scene, prep, i, j) if prep is not None else None
            for n, name, gone in removals(stages or []):
                name = name.replace(" + ", "_").replace(" ", "_")
                self._match_lines(f"{base}/removed/{n}_{name}", gone * s, shift,
                                  removed_colour(n))
            if (i, j) in index:
                self._match_lines(f"{base}/kept", m.of_pair(index[(i, j)]) * s, shift,
                                  VISIBLE_RGB)

    def _match_lines(self, path: str, xy: np.ndarray, shift: tuple[int, int], colour) -> None:
        """(N, 4) matches (x_i, y_i, x_j, y_j) as segments from frame i to frame j, the pair's
        row of the matches image starting ``shift[1]`` down and frame j ``shift[0]`` right."""
        dx, dy = shift
        ends = np.stack([xy[:, :2] + np.array([0.0, dy]), xy[:, 2:] + np.array([dx, dy])],
                        axis=1).astype(np.float32)
        self._at()
        self.stream.log(path, self.rr.LineStrips2D(ends, colors=colour, radii=0.6))
        self.stream.log(f"{path}/ends", self.rr.Points2D(ends.reshape(-1, 2), colors=colour,
                                                        radii=1.5))

    def flows(self, scene) -> None:
        """Per frame t: the flow t -> t+1 in the colour wheel (JPEG; saturation 1 at the
        clip's largest consecutive motion) and its cycle-consistency mask."""
        import cv2

        from ompp.viz.overlay import flow_colours
        rr = self.rr
        pairs = set(scene.flow_pairs())
        steps = [t for t in range(scene.n_frames - 1) if (t, t + 1) in pairs]
        top = max([float(np.abs(np.asarray(scene.flow(t, t + 1), np.float32)).max())
                   for t in steps] + [1e-6])
        for t in steps:
            f = _shrink(np.asarray(scene.flow(t, t + 1), np.float32), self.cfg.max_side,
                        cv2.INTER_AREA)
            mask = _shrink(np.asarray(scene.mask(t, t + 1)).astype(np.uint8),
                           self.cfg.max_side, cv2.INTER_NEAREST)
            self._at(frame=t)
            self.stream.log(f"{FLOW}/colour", rr.Image(flow_colours(f, top)).compress(
                jpeg_quality=self.cfg.jpeg_quality))
            self.stream.log(f"{FLOW}/cycle_mask", rr.SegmentationImage(mask))


class Tee:
    """Streams of one recording written alike: each call goes to every stream in turn."""

    def __init__(self, *streams):
        self.streams = streams

    def __getattr__(self, name):
        calls = [getattr(s, name) for s in self.streams]

        def call(*args, **kwargs):
            return [c(*args, **kwargs) for c in calls][0]
        return call


def recording_name(source, cfg, variant: str | None = None) -> str:
    """``clip · cpu · seed 1234`` (``clip · <variant> · cpu · seed 1234`` for a variant of an
    experiment): what the viewer's recording list shows for a run."""
    if source is None or not isinstance(source, (str, Path)):
        what = "array" if source is not None else "run"
    else:
        p = Path(source)
        what = p.parent.name if p.name == "frames" and p.parent.name else (p.stem or str(p))
    return " · ".join([what, *([variant] if variant else []), cfg.name,
                       f"seed {cfg.train.seed}"])


def _rerun():
    try:
        import rerun
    except ImportError as e:
        raise OmppInputError("recordings need rerun-sdk (pip install -e .): " + str(e)) from e
    return rerun
