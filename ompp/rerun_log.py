"""Rerun recordings of a run: the one module that logs (rerun-sdk, pinned in pyproject.toml).

Entity paths are the constants below; timelines are ``iteration`` (fitting) and ``frame``
(video time). Images are JPEG, depth is 16-bit millimetres of the depth maps' own units,
and everything is logged at the working resolution scaled to ``LogConfig.max_side`` (depth
to ``LogConfig.depth_max_side``, as Rerun stores depth uncompressed), so a
recording stays small. ``NullRecorder`` has the same methods and does nothing: code that
logs never checks whether logging is on.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import torch

from ompp.config import InferenceConfig, LogConfig
from ompp.errors import OmppInputError
from ompp.queries import grid_queries

APP_ID = "ompp"
ITERATION = "iteration"
FRAME = "frame"

LOSS = "fit/loss"                 # fit/loss/<term>: every loss term and the total
LR = "fit/lr"                     # fit/lr/<group>
GRAD_NORM = "fit/grad_norm"       # fit/grad_norm/<group>
CORRESPONDENCES = "fit/correspondences"  # .../flow and .../longterm per step
VIDEO = "video"
RGB = "video/rgb"                 # the frames (JPEG), on the frame timeline
TRACKS = "video/rgb/tracks"       # current (or final) track points over the frames
TRAILS = "video/rgb/trails"       # their recent path
FINAL_TRACKS = "video/rgb/final_tracks"  # tracks of the finished fit (frame timeline only)
FINAL_TRAILS = "video/rgb/final_trails"
DEPTH = "depth/optimised"         # current depth maps (mm)
DEPTH_PRIOR = "depth/prior"       # the prior they started from (mm)
OCCLUSION = "occlusion/predicted"  # predicted occlusion of a grid of points, per frame
MATCHES = "prep/matches"          # long-term matches of sample pairs
FLOW = "prep/flow"                # flow of consecutive frames and its cycle mask
NOTEBOOK = "notebook"             # notebook/<name>/...: what a step-by-step notebook shows

VISIBLE_RGB = (40, 220, 90)
OCCLUDED_RGB = (230, 40, 40)


class NullRecorder:
    """Logging switched off: every method accepts the arguments and does nothing."""

    enabled = False

    def __getattr__(self, name):
        return lambda *a, **k: None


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
    return p.with_name(p.stem + ".partial.rrd")


def _file_stream(path: str | Path, cfg: LogConfig, blueprint):
    """A stream writing to ``partial_path(path)`` with ``blueprint`` (or none) as default."""
    from ompp.outputs import check_output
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
    def to_file(path: str | Path, cfg: LogConfig = LogConfig(), blueprint: bool = True
                ) -> "Recorder":
        """A recorder writing the ``.rrd`` at ``path`` (``partial_path(path)`` until closed)."""
        rec = Recorder(_file_stream(path, cfg, default_blueprint() if blueprint else None),
                       cfg)
        rec.path = Path(path)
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

    def close(self) -> None:
        """Flush and close the sinks: a file gets its footer (chunk index) only when closed,
        and then takes its final name."""
        self.stream.flush()
        self.stream.disconnect()
        if self.path is not None and partial_path(self.path).exists():
            os.replace(partial_path(self.path), self.path)

    # ---- time ------------------------------------------------------------------------
    def _at(self, iteration: int | None = None, frame: int | None = None) -> None:
        s = self.stream
        s.reset_time()
        if iteration is not None:
            s.set_time(ITERATION, sequence=int(iteration))
        if frame is not None:
            s.set_time(FRAME, sequence=int(frame))

    # ---- anything (the notebooks' own views) -----------------------------------------
    def image(self, path: str, img: np.ndarray, frame: int | None = None,
              iteration: int | None = None) -> None:
        """(H, W, 3) uint8 RGB as JPEG, (H, W) bool/integer as a segmentation (classes),
        (H, W) float as a depth image in millimetres of its units."""
        rr = self.rr
        img = np.asarray(img)
        self._at(iteration, frame)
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
        from ompp.depth_maps import downsample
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
    def replay_history(self, history: list[dict]) -> None:
        """The per-step scalars of a fit resumed from a checkpoint (``row["step"]`` each), so
        that the recording of a rerun shows the whole fit, not only its last steps."""
        for row in history:
            self.fit_step(int(row["step"]), row)

    def fit_step(self, step: int, row: dict) -> None:
        """Scalars of one step: loss terms (``row`` keys not in the bookkeeping set), learning
        rates ``lr/<group>``, gradient norms ``grad/<group>`` and correspondence counts."""
        rr = self.rr
        self._at(iteration=step)
        for k, v in row.items():
            if k in ("step", "n_flow", "n_longterm"):
                continue
            if k.startswith("lr/"):
                path = f"{LR}/{k[3:]}"
            elif k.startswith("grad/"):
                path = f"{GRAD_NORM}/{k[5:]}"
            else:
                path = f"{LOSS}/{k}"
            if math.isfinite(v):
                self.stream.log(path, rr.Scalars(float(v)))
        self.stream.log(f"{CORRESPONDENCES}/flow", rr.Scalars(float(row.get("n_flow", 0))))
        self.stream.log(f"{CORRESPONDENCES}/longterm", rr.Scalars(float(row.get("n_longterm", 0))))

    def snapshot_due(self, step: int, last: bool = False) -> bool:
        return self.cfg.every > 0 and (last or step % self.cfg.every == 0)

    def snapshot(self, step: int, model, inference: InferenceConfig) -> None:
        """Current depth maps, the predicted occlusion of a grid of points from the middle
        frame, and the current tracks of ``cfg.track_points`` query points."""
        from ompp.inference import track
        n = model.n_frames
        size = (model.cam.width, model.cam.height)
        with torch.no_grad():
            self._depth(DEPTH, model.depth.full(), iteration=step)
            grid = occlusion_grid(n, size, self.cfg.occlusion_grid)
            queries = grid_queries(0, size, self.cfg.track_points)
            tracks, occ = track(model, np.concatenate([grid, queries]), inference)
        g = len(grid)
        self._occlusion(step, occ[:g], size)
        self.tracks(tracks[g:], occ[g:], size, iteration=step)

    def _occlusion(self, step: int, occ: np.ndarray, size: tuple[int, int]) -> None:
        gh, gw = occlusion_grid_shape(size, self.cfg.occlusion_grid)
        for t in range(occ.shape[1]):
            self._at(step, t)
            self.stream.log(OCCLUSION, self.rr.SegmentationImage(
                occ[:, t].reshape(gh, gw).astype(np.uint8)))

    def tracks(self, tracks: np.ndarray, occluded: np.ndarray, size: tuple[int, int],
               iteration: int | None = None, final: bool = False) -> None:
        """(Q, T, 2) working-pixel tracks and (Q, T) occlusion as points over the frames
        (green visible, red occluded) with trails of the last ``cfg.trail_frames`` frames;
        ``final`` ones go to ``FINAL_TRACKS`` on the frame timeline alone."""
        points, trails = (FINAL_TRACKS, FINAL_TRAILS) if final else (TRACKS, TRAILS)
        if final and len(tracks) > self.cfg.final_tracks:
            keep = np.linspace(0, len(tracks) - 1, self.cfg.final_tracks).round().astype(int)
            tracks, occluded = tracks[keep], occluded[keep]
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

    # ---- preparation -----------------------------------------------------------------
    def matches(self, scene, prep=None, max_pairs: int = 4,
                pairs: list[tuple[int, int]] | None = None) -> None:
        """Long-term matches of frame pairs (``pairs``, else ``max_pairs`` evenly chosen
        matched pairs), as points in both frames: those the fit uses (``<pair>/kept``) and,
        for a feature-map matcher (DINOv2, dense SIFT) with the scene's ``prep`` config, those
        left after each filter of the chain (``<pair>/<k>_<stage>``)."""
        from data_prep.scene import match_stages
        m = scene.matches()
        s = _scale(scene.size, self.cfg.max_side)
        index = {(int(a), int(b)): k for k, (a, b) in enumerate(m.pairs)}
        if pairs is None:
            pairs = [tuple(int(v) for v in m.pairs[k]) for k in
                     np.linspace(0, len(m.pairs) - 1, min(max_pairs, len(m.pairs))).astype(int)]
        for i, j in pairs:
            base = f"{MATCHES}/{i:03d}_{j:03d}"
            if (i, j) in index:
                self._pair_points(f"{base}/kept", i, j, m.of_pair(index[(i, j)]) * s)
            stages = match_stages(scene, prep, i, j) if prep is not None else None
            for n, (name, xy, _) in enumerate(stages or []):
                slug = name.replace(" + ", "_").replace(" ", "_")
                self._pair_points(f"{base}/{n}_{slug}", i, j, xy * s)

    def _pair_points(self, path: str, i: int, j: int, xy: np.ndarray) -> None:
        self._at()
        self.stream.log(f"{path}/frame_{i}", self.rr.Points2D(xy[:, :2], radii=1.5))
        self.stream.log(f"{path}/frame_{j}", self.rr.Points2D(xy[:, 2:], radii=1.5))

    def flows(self, scene) -> None:
        """Per frame t: the flow t -> t+1 in the colour wheel (JPEG; saturation 1 at the
        clip's largest consecutive motion) and its cycle-consistency mask."""
        import cv2

        from ompp.overlay import flow_colours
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


def occlusion_grid_shape(size: tuple[int, int], cells: int) -> tuple[int, int]:
    w, h = size
    gw = max(2, cells)
    return max(2, round(gw * h / w)), gw


def occlusion_grid(n_frames: int, size: tuple[int, int], cells: int) -> np.ndarray:
    """(gh * gw, 3) queries (t, x, y) on a grid of the middle frame."""
    gh, gw = occlusion_grid_shape(size, cells)
    w, h = size
    ys, xs = np.meshgrid(np.linspace(0, h - 1, gh), np.linspace(0, w - 1, gw), indexing="ij")
    t = np.full(xs.size, n_frames // 2, np.float64)
    return np.stack([t, xs.ravel(), ys.ravel()], 1)


def default_blueprint():
    """Loss curves (and, in tabs, learning rates, gradient norms, correspondence counts)
    beside the frames with tracks; depth, prior and occlusion below. It opens on the
    ``iteration`` timeline: the views then show the last frame as the fit goes; on the
    ``frame`` timeline they replay the video at the latest snapshot, with the final tracks."""
    import rerun.blueprint as rrb
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Vertical(
                    rrb.TimeSeriesView(origin=LOSS, name="loss terms"),
                    rrb.Tabs(
                        rrb.TimeSeriesView(origin=GRAD_NORM, name="gradient norms"),
                        rrb.TimeSeriesView(origin=LR, name="learning rates"),
                        rrb.TimeSeriesView(origin=CORRESPONDENCES, name="correspondences"),
                    ),
                    row_shares=[2, 1],
                ),
                rrb.Spatial2DView(origin=VIDEO, name="frames and tracks"),
            ),
            rrb.Horizontal(
                rrb.Spatial2DView(origin=DEPTH, name="depth (optimised)"),
                rrb.Spatial2DView(origin=DEPTH_PRIOR, name="depth prior"),
                rrb.Spatial2DView(origin=OCCLUSION, name="occlusion of the middle frame's grid"),
            ),
            row_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=ITERATION),
    )


def recording_summary(path: str | Path) -> dict[str, dict]:
    """Per entity path of a ``.rrd``: rows (summed over its chunks), whether static, and
    its timelines."""
    import warnings

    import rerun.chunk as chunk
    with warnings.catch_warnings():
        # a stream still open (or a viewer's byte stream) has no footer: read it whole
        warnings.simplefilter("ignore")
        reader = chunk.RrdReader(str(path))
    try:
        store = reader.store()
    except RuntimeError:
        store = reader.stream().collect()
    out: dict[str, dict] = {}
    for line in str(store.summary()).splitlines():
        parts = line.split(" rows=")
        if len(parts) != 2:
            continue
        rows, rest = parts[1].split(" ", 1)
        timelines = {t.strip(" '") for t in rest.split("timelines=[", 1)[1].split("]")[0]
                     .split(",") if t.strip(" '")}
        e = out.setdefault(parts[0], dict(rows=0, static=False, timelines=set()))
        e["rows"] += int(rows)
        e["static"] |= "static=True" in rest
        e["timelines"] |= timelines
    return out


def _rerun():
    try:
        import rerun
    except ImportError as e:
        raise OmppInputError("recordings need rerun-sdk (pip install -e .): " + str(e)) from e
    return rerun
