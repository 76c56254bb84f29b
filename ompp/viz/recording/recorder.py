"""``Recorder``: a run logged to a Rerun recording, the one place that writes them
(rerun-sdk, pinned in pyproject.toml).

This module holds the stream, its file and the primitives (images, points, lines, series,
the run's identity and metrics); what is logged of each part of a run is split by subject
into mixins: ``log_inputs`` (frames, depth, matches, flows), ``log_fit`` (step records,
snapshots, residuals) and ``log_tracks`` (tracks, queries, truth)."""

from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path

import numpy as np

from ompp.common.errors import OmppInputError
from ompp.config import LogConfig
from ompp.viz.recording.blueprint import default_blueprint
from ompp.viz.recording.entities import (APP_ID, BACKEND, COMMAND, CONFIG, FLOW, FRAME, ITERATION,
                                         METRICS, OCCLUDED_RGB, OCCLUSION, VISIBLE_RGB)
from ompp.viz.recording.log_fit import FitLog
from ompp.viz.recording.log_inputs import InputsLog
from ompp.viz.recording.log_scores import ScoresLog
from ompp.viz.recording.log_tracks import TracksLog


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


class Recorder(InputsLog, FitLog, TracksLog, ScoresLog):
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
    def to_file(path: str | Path, cfg: LogConfig = LogConfig(), blueprint=True,
                close_at_exit: bool = False) -> "Recorder":
        """A recorder writing the ``.rrd`` at ``path`` (``partial_path(path)`` until closed).
        ``blueprint``: True for the fitting layout, False (or None) for Rerun's own, or a
        ``rerun.blueprint.Blueprint``. ``close_at_exit``: also close it when the
        interpreter exits (a notebook's kernel shutting down), for a recording that stays
        open while a reader plays with sliders."""
        if blueprint is True:
            blueprint = default_blueprint()
        rec = Recorder(_file_stream(path, cfg, blueprint or None), cfg)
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

    def backend(self, name: str) -> None:
        """The backend that computes the fit (``ompp.model.backend.Backend.name``, for
        example ``fast/numba``), as a text document (``run/backend``) and a property."""
        rr = self.rr
        self.stream.log(BACKEND, rr.TextDocument(name), static=True)
        self.stream.send_property("backend", rr.AnyValues(name=name))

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

    def _log_at(self, path: str, *archetypes, iteration: int | None = None,
                frame: int | None = None, timeline: str = ITERATION) -> None:
        """Log at that time, or static where neither is given: the viewer shows data only
        on the timelines it was logged on, and a log with no time is on none of ours (only
        the SDK's own ``log_time``)."""
        self._at(iteration, frame, timeline)
        self.stream.log(path, *archetypes, static=iteration is None and frame is None)

    # ---- anything (the notebooks' own views) -----------------------------------------
    def image(self, path: str, img: np.ndarray, frame: int | None = None,
              iteration: int | None = None, timeline: str = ITERATION) -> None:
        """(H, W, 3) uint8 RGB as JPEG, (H, W) bool/integer as a segmentation (classes),
        (H, W) float as a depth image in millimetres of its units; ``iteration`` counts on
        ``timeline`` (a notebook's sliders use a ``setting`` timeline of their own)."""
        rr = self.rr
        img = np.asarray(img)
        at = dict(iteration=iteration, frame=frame, timeline=timeline)
        if img.ndim == 3:
            self._log_at(path, rr.Image(img).compress(jpeg_quality=self.cfg.jpeg_quality), **at)
        elif img.dtype == bool or np.issubdtype(img.dtype, np.integer):
            self._log_at(path, rr.SegmentationImage(img.astype(np.uint8)), **at)
        else:
            self._depth(path, img[None], iteration, first_frame=frame)

    def points(self, path: str, xy: np.ndarray, colors=None, radii: float = 1.5,
               frame: int | None = None, iteration: int | None = None) -> None:
        """(N, 2) pixel points or (N, 3) 3-D points."""
        rr = self.rr
        xy = np.asarray(xy, np.float32)
        kind = rr.Points2D if xy.shape[1] == 2 else rr.Points3D
        self._log_at(path, kind(xy, colors=colors, radii=radii), iteration=iteration,
                     frame=frame)

    def lines(self, path: str, strips: np.ndarray, colors=None, radii: float = 0.5,
              frame: int | None = None, iteration: int | None = None) -> None:
        """(N, K, 2) or (N, K, 3) line strips."""
        rr = self.rr
        strips = np.asarray(strips, np.float32)
        kind = rr.LineStrips2D if strips.shape[-1] == 2 else rr.LineStrips3D
        self._log_at(path, kind(strips, colors=colors, radii=radii), iteration=iteration,
                     frame=frame)

    def series(self, path: str, values, timeline: str = FRAME, start: int = 0) -> None:
        """One scalar per step of ``timeline`` (``frame`` or ``iteration``), from ``start``."""
        rr = self.rr
        for k, v in enumerate(np.asarray(values, np.float64).ravel()):
            self.stream.reset_time()
            self.stream.set_time(timeline, sequence=start + k)
            if math.isfinite(v):
                self.stream.log(path, rr.Scalars(float(v)))

    # ---- inputs ----------------------------------------------------------------------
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
