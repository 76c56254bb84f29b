"""``ompp demo``, ``ompp track`` and ``ompp track-many``: from a video (or the synthetic
demo) and queries to a tracks file, an overlay and a recording."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ompp.cli.paths import check_outputs, queries_for, refuse, video_name
from ompp.cli.settings import build_config, log, resolve_device
from ompp.common.errors import OmppInputError
from ompp.common.options import RunOptions
from ompp.viz.overlay import TRAIL

DEMO_FRAMES = 16
"""Frames of the demo's synthetic video (256x192): with the ``demo`` preset it fits within
about 3 minutes on one core."""


def cmd_demo(args) -> int:
    from data_prep.synthetic import SyntheticSpec, make_video
    from data_prep.video import DEFAULT_FPS
    from ompp.api import Tracks
    from ompp.common.outputs import check_work_folder
    from ompp.evaluation.datasets import load_annotated
    from ompp.evaluation.evaluate import score
    from ompp.evaluation.metrics import Truth, strided_queries
    from ompp.run.pipeline import run_tracker
    from ompp.viz.overlay import OverlayStyle, write_overlay
    cfg = build_config(args)
    out = check_work_folder(args.out, "--out")
    t0 = time.perf_counter()
    video = make_video(SyntheticSpec(n_frames=DEMO_FRAMES, seed=args.seed or 0))
    folder = video.save(out / "video")
    log(f"[demo] synthetic video: {video.frames.shape[0]} frames "
        f"{video.frames.shape[2]}x{video.frames.shape[1]}, {len(video.points)} tracks -> {folder}")
    ann = load_annotated(folder)
    q, gt, gt_occ = strided_queries(ann.points, ann.occluded)
    rec = open_recorder(args.rrd, cfg, "synthetic demo")
    res = run_tracker(folder / "frames", q, cfg, out / "work", RunOptions(
        device=resolve_device(args.device), log=log, recorder=rec, truth=(gt, gt_occ),
        close_recorder=False))
    m = score(Truth(q, gt, gt_occ, ann.width, ann.height), res.tracks, res.occluded, "strided")
    if rec is not None:
        rec.metrics(m.headline())
        rec.close()
    Tracks(res.tracks, res.occluded, q, confidence=res.confidence).save(out / "tracks.npz")
    write_overlay(out / "overlay.mp4", video.frames, res.tracks, res.occluded,
                  OverlayStyle(fps=DEFAULT_FPS))
    log(f"[demo] strided, {len(q)} queries: AJ {m.AJ:.1f}  delta_avg {m.delta_avg:.1f}  "
        f"OA {m.OA:.1f}  TC {m.TC:.2f}")
    log(f"[demo] wrote {out / 'tracks.npz'} and {out / 'overlay.mp4'} "
        f"({time.perf_counter() - t0:.0f} s in all)")
    report_recording(args.rrd)
    return 0


@dataclass(frozen=True)
class TrackFiles:
    """What ``track_to_files`` writes for one video: the tracks ``out`` (.npz), its work
    folder, and where asked an overlay video (``overlay_tracks`` of them drawn, at ``fps``,
    trails of ``trail`` frames, coloured by ``colour_by``) and a recording ``rrd`` (opened
    in the worker process that runs the video)."""
    out: Path
    work: Path
    overlay: Path | None = None
    overlay_tracks: int | None = None
    fps: float | None = None
    rrd: Path | None = None
    trail: int = TRAIL
    colour_by: str = "auto"


def track_to_files(source, queries, cfg, files: TrackFiles, options: RunOptions) -> dict:
    """Track ``queries`` ((Q, 3) rows t, x, y or ``DenseQueries``) through ``source`` and
    write ``files``; returns the run's timings. One video of ``track`` and ``track-many``."""
    from ompp.api import Tracks
    out, work, log = files.out, files.work, options.log
    overlay, overlay_tracks = files.overlay, files.overlay_tracks
    if files.rrd is not None and options.recorder is None:
        options = options.but(recorder=open_recorder(files.rrd, cfg, source))
    from ompp.run.pipeline import DenseQueries, run_tracker
    from ompp.viz.overlay import pick_tracks
    if isinstance(queries, DenseQueries):
        # every pixel: the tracks stream to the file instead of being held in memory
        from data_prep.video import probe_video
        from ompp.common.outputs import TracksWriter
        n_frames, wi, hi = probe_video(source)
        rows, cols = queries.grid_shape(wi, hi)
        drawn = pick_tracks(rows * cols, overlay_tracks, (hi, wi)) if overlay else ()
        writer = TracksWriter(out, rows * cols, n_frames, keep=drawn)
        try:
            res = run_tracker(source, queries, cfg, work, options.but(sink=writer))
            writer.close(res.queries, grid_shape=np.array([rows, cols]))
        except BaseException:
            writer.abort()
            raise
        tracks, occluded, n_all = writer.kept, writer.occluded[writer.keep], rows * cols
        conf = writer.confidence[writer.keep].astype(np.float32)
    else:
        res = run_tracker(source, queries, cfg, work, options)
        Tracks(res.tracks, res.occluded, res.queries, confidence=res.confidence).save(out)
        drawn = pick_tracks(len(res.tracks), overlay_tracks, res.scene.input_size[::-1])
        tracks, occluded, n_all = res.tracks[drawn], res.occluded[drawn], len(res.tracks)
        conf = res.confidence[drawn]
    log(f"[track] wrote {out}")
    if overlay:
        from data_prep.video import read_video, video_fps
        from ompp.viz.overlay import OverlayStyle, write_overlay
        rate = files.fps or video_fps(source)
        n = write_overlay(Path(overlay), read_video(source), tracks, occluded, OverlayStyle(
            fps=rate, max_tracks=0, trail=files.trail, colour_by=files.colour_by),
            confidence=conf)
        log(f"[track] wrote {overlay}: {n} of {n_all} tracks at {rate:g} fps"
            + ("" if n == n_all else " (--overlay-tracks 0 draws every one)"))
    return res.seconds


def check_query_flags(args) -> None:
    given = [o for o, v in (("--queries", args.queries), ("--grid", args.grid),
                            ("--dense", args.dense)) if v is not None]
    if len(given) != 1:
        raise OmppInputError(f"{args.command}: expected one of --queries FILE, --grid N or "
                             f"--dense FRAME, found {' and '.join(given) if given else 'none'}")


def chosen_queries(args, source, queries_file=None):
    """The queries of ``--queries`` (``queries_file`` for it where given), ``--grid`` or
    ``--dense`` for the video ``source``, and a phrase saying which; exactly one of them."""
    from data_prep.video import probe_video
    from ompp.run.pipeline import DenseQueries
    from ompp.tracking.queries import load_queries, square_grid
    check_query_flags(args)
    if args.queries:
        queries = load_queries(queries_file or args.queries)
        return queries, f"{len(queries)} queries"
    if args.grid:
        _, w, h = probe_video(source)
        return (square_grid(args.grid, w, h, args.grid_frame),
                f"a {args.grid} x {args.grid} grid on frame {args.grid_frame}")
    return (DenseQueries(args.dense, args.dense_stride),
            f"every {args.dense_stride}th pixel of frame {args.dense}"
            if args.dense_stride > 1 else f"every pixel of frame {args.dense}")


def cmd_track(args) -> int:
    check_query_flags(args)
    cfg = build_config(args)
    out = Path(args.out)
    work = Path(args.work) if args.work else out.with_name(out.stem + "_work")
    check_outputs(out, args.overlay, args.rrd, work, inputs={
        "the input video": Path(args.input), "the queries file": args.queries,
        "the --supervise tracks": args.supervise})
    from ompp.api import Tracks
    supervise = Tracks.load(args.supervise) if args.supervise else None
    queries, what = chosen_queries(args, args.input)
    log(f"[track] {what}, preset {cfg.name}, work folder {work}")
    files = TrackFiles(out, work, Path(args.overlay) if args.overlay else None,
                       args.overlay_tracks, args.fps, trail=args.trail,
                       colour_by=args.colour_by)
    track_to_files(args.input, queries, cfg, files, RunOptions(
        device=resolve_device(args.device), log=log,
        recorder=open_recorder(args.rrd, cfg, args.input), supervise=supervise))
    report_recording(args.rrd)
    return 0


def cmd_track_many(args) -> int:
    from ompp.run.jobs import PrefixLog, Task, run_tasks
    cfg = build_config(args)
    from ompp.common.outputs import check_work_folder
    out = check_work_folder(args.out, "--out")
    device = resolve_device(args.device)
    tasks = []
    for inp in args.inputs:
        name = video_name(Path(inp))
        # bad input fails here, before any work
        per_video = queries_for(Path(args.queries), name) if args.queries else None
        try:
            queries, _ = chosen_queries(args, inp, per_video)
        except OmppInputError as e:
            if not args.grid:      # a bad queries file: before any work
                raise
            # --grid reads each video's size: one that does not open fails alone
            tasks.append(Task(name, refuse, (str(e),)))
            continue
        check_outputs(out / f"{name}.npz", out / f"{name}.mp4" if args.overlay else None,
                      out / f"{name}.rrd" if args.rrd else None, out / f"{name}_work",
                      inputs={f"the input video {inp}": Path(inp),
                              "its queries file": per_video})
        files = TrackFiles(out / f"{name}.npz", out / f"{name}_work",
                           out / f"{name}.mp4" if args.overlay else None, args.overlay_tracks,
                           args.fps, out / f"{name}.rrd" if args.rrd else None, args.trail,
                           args.colour_by)
        tasks.append(Task(name, track_to_files, (inp, queries, cfg, files,
                                                 RunOptions(device=device,
                                                            log=PrefixLog(name)))))
    log(f"[track-many] {len(tasks)} videos, preset {cfg.name}, "
        + (f"Ray at {args.ray}" if args.ray else f"{args.jobs} worker process(es)")
        + f", {args.threads or 1} thread(s) each, outputs in {out}")
    outcomes = run_tasks(tasks, jobs=args.jobs, threads=args.threads or 1,
                         ray_address=args.ray, log=log)
    failed = [o for o in outcomes if not o.ok]
    log(f"[track-many] {len(outcomes) - len(failed)} of {len(outcomes)} videos tracked"
        + "".join(f"\n  failed: {o.name}: {o.error}" for o in failed))
    return 1 if failed else 0


def open_recorder(path, cfg, source=None):
    """The recorder of ``--rrd PATH`` (None without), named after the input, preset and seed,
    holding the config and this command line."""
    if not path:
        return None
    from ompp.viz.recording import Recorder, recording_name
    rec = Recorder.to_file(path, cfg.log)
    rec.identify(recording_name(source, cfg), cfg, ["ompp", *sys.argv[1:]])
    return rec


def report_recording(path) -> None:
    if path:
        log(f"[rerun] wrote {path} ({Path(path).stat().st_size / 2 ** 20:.1f} MiB); "
            f"open it with: ompp view {path}")
