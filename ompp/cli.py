"""The ``ompp`` command line: demo, track, eval. Bad input ends with a one-line error."""

from __future__ import annotations

import argparse
import errno
import sys
import time
from pathlib import Path

import os

import numpy as np

from data_prep.config import (DEPTH_MODEL_IDS, DINO_MODEL, DepthPriorConfig, FlowConfig,
                              MatchConfig)
from ompp.config import (ABLATIONS, PRESETS, InferenceConfig, choices, preset, with_ablation,
                         with_fields, with_iterations)
from ompp.evaluation.datasets import QUERY_MODES
from ompp.evaluation.downloads import ARCHIVES
from ompp.common.errors import FitError, FitInterrupted, OmppInputError
from ompp.viz.overlay import COLOUR_BY, OVERLAY_MAX_TRACKS, POSITION_COLOURS_FROM, TRAIL

OMP_SPIN_COUNT = "30000"
"""GOMP_SPINCOUNT for runs of the CLI that do not set it: torch's idle OpenMP threads spin
this long (a few tens of microseconds) before they sleep, instead of GNU OpenMP's default,
during which an idle worker holds a core that the training step's compiled kernels use for
their second thread (the 98k-point step with 2 threads: 1.0 s at the default, 0.77 s)."""


def resolve_device(name):
    from ompp.common.device import resolve_device as resolve
    return resolve(name)


def log(msg: str) -> None:
    print(msg, flush=True)


def build_config(args):
    cfg = preset(args.preset)
    if getattr(args, "ablation", "full") != "full":
        cfg = with_ablation(cfg, args.ablation)
    from ompp.config import with_priors, with_seed
    cfg = with_priors(cfg, flow=args.flow, flow_weights=args.flow_weights, depth=args.depth,
                      depth_weights=args.depth_weights, matches=args.matches,
                      dino_weights=args.dino_weights)
    cfg = with_seed(cfg, args.seed)
    if getattr(args, "iterations", None) is not None:
        cfg = with_iterations(cfg, args.iterations)
        log(f"[config] {args.iterations} steps, schedules scaled")
    if getattr(args, "set", None):
        cfg = with_fields(cfg, parse_settings(args.set))
        log(f"[config] {', '.join(args.set)}")
    return cfg


def parse_settings(items: list[str]) -> dict[str, object]:
    """``["train.iterations=600", "grids.spatial_resolutions=(8, 64)"]`` -> a dict for
    ``with_fields`` (values read as Python literals, else kept as text)."""
    import ast
    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name:
            raise OmppInputError(f"--set {item!r}: expected section.field=value")
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            value = text
        out[name.strip()] = None if text.strip() == "None" else value
    return out


def write_results(path: Path, head: str, results: dict, failed: list[str]) -> None:
    """The eval table: JSON (every metric, per video and method) for a ``.json`` path, else
    the text table as printed; written whole or not at all."""
    import json
    from ompp.evaluation.evaluate import format_table
    from ompp.common.outputs import write_text
    if path.suffix == ".json":
        text = json.dumps(dict(settings=head, results=results, failed=failed), indent=1,
                          default=float)
    else:
        text = "\n".join([head, format_table(results) if results else ""] +
                         [f"failed: {f}" for f in failed]) + "\n"
    write_text(path, text)


def check_outputs(out=None, overlay=None, rrd=None, work=None, inputs=None) -> None:
    """Every path a run will write, checked before any work (a bad one would otherwise
    fail only after the whole fit); none may be one of ``inputs`` (``{"the input video":
    path}``)."""
    from ompp.common.outputs import check_output, check_work_folder, refuse_overwriting
    if out is not None:
        check_output(out, "--out", ".npz")
    if overlay is not None:
        check_output(overlay, "--overlay", ".mp4")
    if rrd is not None:
        check_output(rrd, "--rrd", ".rrd")
    if work is not None:
        check_work_folder(work)
    refuse_overwriting({"--out": out, "--overlay": overlay, "--rrd": rrd}, inputs or {})


DEMO_FRAMES = 16
"""Frames of the demo's synthetic video (256x192): with the ``demo`` preset it fits within
about 3 minutes on one core."""


def cmd_demo(args) -> int:
    from data_prep.synthetic import SyntheticSpec, make_video
    from data_prep.video import DEFAULT_FPS
    from ompp.api import Tracks
    from ompp.evaluation.datasets import load_annotated
    from ompp.evaluation.evaluate import score
    from ompp.evaluation.metrics import strided_queries
    from ompp.viz.overlay import write_overlay
    from ompp.run.pipeline import run_tracker
    from ompp.common.outputs import check_work_folder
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
    res = run_tracker(folder / "frames", q, cfg, out / "work", device=resolve_device(args.device),
                      log=log, recorder=rec, truth=(gt, gt_occ), close_recorder=False)
    m = score(ann, q, gt, gt_occ, res.tracks, res.occluded, "strided")
    if rec is not None:
        rec.metrics({k: m[k] for k in ("AJ", "delta_avg", "OA", "TC")})
        rec.close()
    Tracks(res.tracks, res.occluded, q).save(out / "tracks.npz")
    write_overlay(out / "overlay.mp4", video.frames, res.tracks, res.occluded, DEFAULT_FPS)
    log(f"[demo] strided, {len(q)} queries: AJ {m['AJ']:.1f}  delta_avg {m['delta_avg']:.1f}  "
        f"OA {m['OA']:.1f}  TC {m['TC']:.2f}")
    log(f"[demo] wrote {out / 'tracks.npz'} and {out / 'overlay.mp4'} "
        f"({time.perf_counter() - t0:.0f} s in all)")
    report_recording(args.rrd)
    return 0


def track_to_files(source, queries, cfg, out: Path, work: Path, device,
                   log=print, recorder=None, overlay: Path | None = None,
                   overlay_tracks: int | None = None, fps: float | None = None,
                   supervise=None, rrd: Path | None = None, trail: int = TRAIL,
                   colour_by: str = "auto") -> dict:
    """Track ``queries`` ((Q, 3) rows t, x, y or ``DenseQueries``) through ``source`` and
    write ``out`` (.npz) and, when asked, an overlay video; returns the run's timings. One
    video of ``track`` and ``track-many``; ``rrd`` opens a recording there (in the worker
    process that runs it) when no ``recorder`` is given."""
    from ompp.api import Tracks
    if rrd is not None and recorder is None:
        recorder = open_recorder(rrd, cfg, source)
    from ompp.viz.overlay import pick_tracks
    from ompp.run.pipeline import DenseQueries, run_tracker
    if isinstance(queries, DenseQueries):
        # every pixel: the tracks stream to the file instead of being held in memory
        from data_prep.video import probe_video
        from ompp.common.outputs import TracksWriter
        n_frames, wi, hi = probe_video(source)
        rows, cols = queries.grid_shape(wi, hi)
        drawn = pick_tracks(rows * cols, overlay_tracks, (hi, wi)) if overlay else ()
        writer = TracksWriter(out, rows * cols, n_frames, keep=drawn)
        try:
            res = run_tracker(source, queries, cfg, work, device=device, log=log,
                              recorder=recorder, supervise=supervise, sink=writer)
            writer.close(res.queries, grid_shape=np.array([rows, cols]))
        except BaseException:
            writer.abort()
            raise
        tracks, occluded, n_all = writer.kept, writer.occluded[writer.keep], rows * cols
    else:
        res = run_tracker(source, queries, cfg, work, device=device, log=log,
                          recorder=recorder, supervise=supervise)
        Tracks(res.tracks, res.occluded, res.queries).save(out)
        drawn = pick_tracks(len(res.tracks), overlay_tracks, res.scene.input_size[::-1])
        tracks, occluded, n_all = res.tracks[drawn], res.occluded[drawn], len(res.tracks)
    log(f"[track] wrote {out}")
    if overlay:
        from data_prep.video import read_video, video_fps
        from ompp.viz.overlay import write_overlay
        rate = fps or video_fps(source)
        n = write_overlay(Path(overlay), read_video(source), tracks, occluded, rate, 0,
                          trail=trail, colour_by=colour_by)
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
    track_to_files(args.input, queries, cfg, out, work, resolve_device(args.device), log,
                   recorder=open_recorder(args.rrd, cfg, args.input),
                   overlay=Path(args.overlay) if args.overlay else None,
                   overlay_tracks=args.overlay_tracks, fps=args.fps, supervise=supervise,
                   trail=args.trail, colour_by=args.colour_by)
    report_recording(args.rrd)
    return 0


def video_name(path: Path) -> str:
    """A video's name for its outputs: the file's stem, or the folder's name (its parent's
    for a ``frames`` folder, as in TAP-Vid-style layouts)."""
    p = Path(path)
    if p.is_dir():
        return p.parent.name if p.name == "frames" and p.parent.name else p.name
    return p.stem


def queries_for(spec: Path, name: str) -> Path:
    """The queries of video ``name``: ``spec`` itself, or in a folder ``spec`` the file
    ``name.npy`` (or .txt, .csv)."""
    if not spec.is_dir():
        return spec
    for suffix in (".npy", ".txt", ".csv"):
        if (spec / f"{name}{suffix}").exists():
            return spec / f"{name}{suffix}"
    raise OmppInputError(f"--queries folder {str(spec)!r} has no {name}.npy, .txt or .csv")


def refuse(message: str):
    """A task that fails with ``message`` (a video that could not be opened)."""
    raise OmppInputError(message)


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
        tasks.append(Task(name, track_to_files, (inp, queries, cfg, out / f"{name}.npz",
                                                 out / f"{name}_work", device, PrefixLog(name)),
                          dict(overlay=out / f"{name}.mp4" if args.overlay else None,
                               overlay_tracks=args.overlay_tracks, fps=args.fps,
                               trail=args.trail, colour_by=args.colour_by,
                               rrd=out / f"{name}.rrd" if args.rrd else None)))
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
    from ompp.viz.rerun_log import Recorder, recording_name
    rec = Recorder.to_file(path, cfg.log)
    rec.identify(recording_name(source, cfg), cfg, ["ompp", *sys.argv[1:]])
    return rec


def report_recording(path) -> None:
    if path:
        log(f"[rerun] wrote {path} ({Path(path).stat().st_size / 2 ** 20:.1f} MiB); "
            f"open it with: ompp view {path}")


RRD_MAGIC = b"RRF"
"""How every .rrd file starts (then the format's version digit)."""


def cmd_view(args) -> int:
    """Open recordings in the Rerun viewer (native, or the web viewer with --web); several
    open side by side in its recording list, to compare runs."""
    paths = [Path(a) for a in args.paths]
    for p in paths:
        if p.suffix != ".rrd" or not p.is_file():
            raise OmppInputError(f"{str(p)!r}: expected an existing .rrd recording")
        with open(p, "rb") as f:
            head = f.read(len(RRD_MAGIC))
        if not head:
            raise OmppInputError(f"recording {str(p)!r} is empty: its run was stopped before "
                                 "it wrote anything")
        if head != RRD_MAGIC:
            raise OmppInputError(f"recording {str(p)!r} is not a Rerun recording: expected a "
                                 f"file starting with {RRD_MAGIC!r}, found {head!r}")
    if not args.web and sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise OmppInputError("no display here (DISPLAY and WAYLAND_DISPLAY are unset): use "
                             f"`ompp view --web {' '.join(map(str, paths))}` and open the "
                             "address it prints in a browser")
    exe = rerun_executable()
    # the viewer's own default binds every interface (0.0.0.0): here only what is asked
    cmd = [exe, *map(str, paths), "--bind", args.bind] + (["--serve-web"] if args.web else [])
    return run_viewer(cmd, viewer_env())


def viewer_env() -> dict[str, str]:
    """The viewer's environment: Rerun's usage analytics (and the banner that announces
    them) stay off unless the user has made a choice of their own in Rerun's config
    (``rerun analytics enable``); that choice is kept."""
    import json
    env = dict(os.environ)
    config = Path(env.get("XDG_CONFIG_HOME") or Path.home() / ".config")
    if (config / "rerun" / "analytics.json").is_file():
        return env
    from ompp.evaluation.datasets import user_data
    ours = user_data().parent / "rerun-config"
    (ours / "rerun").mkdir(parents=True, exist_ok=True)
    (ours / "rerun" / "analytics.json").write_text(json.dumps({
        "analytics_enabled": False, "analytics_id": "ompp-off", "metadata": {},
        "config_file_path": str(ours / "rerun" / "analytics.json"),
        "data_dir_path": str(ours / "analytics")}))
    env["XDG_CONFIG_HOME"] = str(ours)
    return env


def run_viewer(cmd: list[str], env: dict[str, str]) -> int:
    """Run the viewer until it exits, or until this process is stopped (Ctrl-C, SIGTERM):
    then the viewer and the server it started are stopped too, not left listening."""
    import contextlib
    import signal
    import subprocess

    def stop(signum, frame):
        raise KeyboardInterrupt
    def signal_all(sig):
        # ``rerun`` on PATH is a Python wrapper that starts the real viewer as its own
        # child: the whole group must go, or the server keeps listening
        if os.name == "posix":
            with contextlib.suppress(ProcessLookupError):
                os.killpg(child.pid, sig)
        else:
            child.send_signal(sig)

    previous = signal.signal(signal.SIGTERM, stop)
    child = subprocess.Popen(cmd, env=env, start_new_session=os.name == "posix")
    try:
        return child.wait()
    except KeyboardInterrupt:
        signal_all(signal.SIGTERM)
        try:
            child.wait(timeout=5)
        except subprocess.TimeoutExpired:
            signal_all(signal.SIGKILL)
            child.wait()
        log("[view] viewer stopped")
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)


def rerun_executable() -> str:
    """The ``rerun`` viewer that came with this interpreter's rerun-sdk (beside
    ``sys.executable``, so an inactive virtual environment still finds its own), else the
    one on PATH."""
    import shutil
    here = Path(sys.executable).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    if here.is_file() and os.access(here, os.X_OK):
        return str(here)
    exe = shutil.which("rerun")
    if exe is None:
        raise OmppInputError("the rerun viewer was found neither beside "
                             f"{sys.executable} nor on PATH (it comes with rerun-sdk)")
    return exe


def cmd_settings(args) -> int:
    """Print every field of the configuration a command with these options would run with,
    and each field's valid values."""
    print(build_config(args).as_text(ranges=True), end="")
    return 0


def cmd_data(args) -> int:
    from ompp.evaluation.downloads import download, download_root, from_file
    from ompp.common.outputs import check_work_folder
    root = check_work_folder(args.to, "--to") if args.to else download_root()
    if args.from_file:
        from_file(args.name, args.from_file, root, log=log)
    else:
        download(args.name, root, url=args.url, sha256=args.sha256, log=log)
    return 0


def cmd_eval(args) -> int:
    from ompp.evaluation.datasets import list_videos
    from ompp.evaluation.evaluate import evaluate_video, format_table
    from ompp.run.jobs import PrefixLog, Task, run_tasks
    from ompp.evaluation.downloads import locate
    from ompp.evaluation.tapvid_pickle import is_tapvid_pickle, unpack
    cfg = build_config(args)
    work = Path(args.work)
    dataset = args.dataset
    if dataset in ARCHIVES and not Path(dataset).exists():
        dataset = locate(dataset)
    if is_tapvid_pickle(dataset):
        check_outputs(work=work)
        size = args.tapvid_size or None
        dataset = unpack(dataset, work / "tapvid" / f"{Path(dataset).stem}_{size or 'stored'}",
                         size)
        log(f"[eval] {args.dataset}: TAP-Vid pickle, {len(list_videos(dataset))} videos "
            f"at {f'{size}x{size}' if size else 'their stored size'} in {dataset}")
    videos = list_videos(dataset, args.truth)
    if args.videos:
        names = [n.strip() for n in args.videos.split(",") if n.strip()]
        unknown = [n for n in names if n not in {v.name for v in videos}]
        if unknown or not names:
            raise OmppInputError(
                f"--videos {args.videos!r}: {', '.join(map(repr, unknown)) or 'no name'} "
                f"not in {args.dataset}; expected names among "
                f"{', '.join(v.name for v in videos)}")
        videos = [v for v in videos if v.name in names]
    from ompp.evaluation.badja import is_joint_video, load_joint_video
    from ompp.evaluation.datasets import load_annotated
    for v in videos:   # damaged or inconsistent annotations: one line, before any work
        if args.truth is None and is_joint_video(v):
            load_joint_video(v)
        else:
            load_annotated(v, args.truth)
    if args.out:
        from ompp.common.outputs import check_output
        check_output(args.out, "--out")
    check_outputs(work=work)
    device = resolve_device(args.device)
    parallel = args.jobs > 1 or args.ray
    tasks = [Task(v.name, evaluate_video, (v, cfg, args.mode, work / v.name),
                  dict(device=device, log=PrefixLog(v.name) if parallel else log,
                       baseline=not args.no_baseline,
                       occlusion_variants=tuple(args.also_occlusion),
                       truth=args.truth)) for v in videos]
    # serial runs keep the process's threads (--threads); workers take one each by default
    outcomes = run_tasks(tasks, jobs=args.jobs, threads=(args.threads or 1) if parallel
                         else None, ray_address=args.ray, log=log)
    results = {o.name: o.value for o in outcomes if o.ok}
    for name, r in results.items():
        m = r["ompp"]
        log(f"[eval] {name}: " + " ".join(f"{k} {m[k]:.1f}" for k in
                                          ("AJ", "delta_avg", "OA", "delta_seg") if k in m))
    failed = [o for o in outcomes if not o.ok]
    head = f"mode {args.mode}, preset {cfg.name}, ablation {args.ablation}, seed {cfg.train.seed}"
    log("\n" + head)
    if results:
        log(format_table(results))
    for o in failed:
        log(f"failed: {o.name}: {o.error}")
    if args.out:
        write_results(Path(args.out), head, results, [f"{o.name}: {o.error}" for o in failed])
        log(f"[eval] wrote {args.out}")
    return 1 if failed else 0


class OneLineParser(argparse.ArgumentParser):
    """Bad arguments end with one line naming the problem (and where help is), as bad
    input does, instead of argparse's usage block."""

    def error(self, message: str):
        self.exit(2, f"ompp: error: {message} (see {self.prog} --help)\n")


def counted(what: str, least: int = 1):
    """An argparse type: an integer of at least ``least`` (argparse names the option
    ``what`` in its message)."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, found {text!r}")
        if v < least:
            raise argparse.ArgumentTypeError(f"expected at least {least}, found {v}")
        return v
    return parse


def positive(what: str):
    """An argparse type: a finite number above 0."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, found {text!r}")
        if not 0 < v < float("inf"):
            raise argparse.ArgumentTypeError(f"expected a number above 0, found {text}")
        return v
    return parse


MAX_SEED = 2 ** 63 - 1
"""The largest seed torch's generators take (numpy's would take more)."""


def seed_value(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer seed, found {text!r}")
    if not 0 <= v <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"expected a seed in [0, 2**63 - 1], found {v}")
    return v


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's help ends with its default (none shown where there is none)."""

    def _get_help_string(self, action):
        d = action.default
        if d is None or d is False or d == [] or d == argparse.SUPPRESS or action.help is None:
            return action.help
        return super()._get_help_string(action)


def parser() -> argparse.ArgumentParser:
    from ompp import __version__
    p = OneLineParser(prog="ompp", description="Track any pixel through a video "
                      "(CaDeX++ test-time optimisation).", formatter_class=HelpFormatter)
    p.add_argument("--version", action="version", version=f"ompp {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    def add(name, help_text):
        return sub.add_parser(name, help=help_text, description=help_text,
                              formatter_class=HelpFormatter)

    def common(sp):
        sp.add_argument("--preset", default="cpu", choices=sorted(PRESETS),
                        help="named configuration: cpu (about 10 min per 32-frame clip on "
                        "one core), paper (the release's values, GPU-sized), demo (600 steps, "
                        "the demo's default), tiny (seconds)")
        sp.add_argument("--seed", type=seed_value, default=None,
                        help="random seed (default: the preset's, 1234)")
        sp.add_argument("--device", default="auto", help="auto, cpu or cuda[:k]")
        sp.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                        help="override a config field, e.g. --set train.iterations=600 or "
                        "--set prep.flow.max_gap=6 (preparation fields are prep.STAGE.FIELD; "
                        "repeatable; names and types are checked)")
        sp.add_argument("--threads", type=counted("--threads"), default=None,
                        help="torch CPU threads (default: torch's; with --jobs or --ray: per "
                        "video, 1)")
        sp.add_argument("--iterations", type=counted("--iterations"), default=None, metavar="N",
                        help="fit N steps with the preset's step schedules scaled to match "
                        "(learning-rate steps, long-term weights, curriculum)")
        g = sp.add_argument_group("learned priors (local weights only; default: the preset's "
                                  "weight-free inputs)")
        g.add_argument("--flow", default=None, choices=choices(FlowConfig, "method"),
                       help="optical flow: OpenCV DIS or RAFT")
        g.add_argument("--flow-weights", default=None, metavar="FILE",
                       help="torchvision RAFT state dict (raft_large or raft_small); without "
                       "it --flow raft loads torchvision's released weights through the torch "
                       "hub cache")
        g.add_argument("--depth", default=None, choices=choices(DepthPriorConfig, "method"),
                       help="depth prior")
        g.add_argument("--depth-weights", default=None, metavar="DIR|ID",
                       help="a ZoeDepth / Depth Anything model: a save_pretrained folder or a "
                       "Hugging Face model id (through its cache; default "
                       f"{DEPTH_MODEL_IDS['zoedepth']} for zoedepth)")
        g.add_argument("--matches", default=None, choices=choices(MatchConfig, "method"),
                       help="long-term matches")
        g.add_argument("--dino-weights", default=None, metavar="DIR|ID",
                       help="a Dinov2Model: a save_pretrained folder or a Hugging Face model "
                       f"id (through its cache; default {DINO_MODEL})")

    def many(sp):
        sp.add_argument("--jobs", type=counted("--jobs"), default=1,
                        help="videos at once, in worker processes (1: one by one)")
        sp.add_argument("--ray", default=None, metavar="ADDRESS",
                        help="run each video as a task on the Ray cluster at ADDRESS ('auto', "
                        "'ray://host:10001'; 'local' starts one here); needs the ray extra")

    def query_options(sp, queries_help):
        sp.add_argument("--queries", default=None, help=f".npy, .txt or .csv of {queries_help}")
        sp.add_argument("--grid", type=counted("--grid"), default=None, metavar="N",
                        help="instead of --queries: an N x N grid of points on frame "
                        "--grid-frame")
        sp.add_argument("--grid-frame", type=counted("--grid-frame", least=0), default=0,
                        metavar="FRAME", help="the frame of the --grid points")
        sp.add_argument("--dense", type=counted("--dense", least=0), default=None,
                        metavar="FRAME", help="instead of --queries: track every pixel of this "
                        "frame (the output adds grid_shape: tracks[r * columns + c] is pixel "
                        "row r, column c)")
        sp.add_argument("--dense-stride", type=counted("--dense-stride"), default=1,
                        metavar="S", help="with --dense: every S-th pixel per axis")

    def overlay_options(sp):
        sp.add_argument("--overlay-tracks", type=counted("--overlay-tracks", least=0),
                        default=None, metavar="N",
                        help="tracks drawn in the overlay: all of them up to "
                        f"{OVERLAY_MAX_TRACKS} (fewer on a small frame, so that they stay "
                        "apart), else that many spread over the queries (default); N: at most "
                        "N; 0: every one")
        sp.add_argument("--trail", type=counted("--trail", least=0), default=TRAIL,
                        metavar="N", help="draw each point's path over its last N frames")
        sp.add_argument("--colour-by", default="auto", choices=list(COLOUR_BY),
                        help="overlay colours: one hue per track (index), by where a track "
                        f"starts as TAP-Vid draws dense tracks (position), or position from "
                        f"{POSITION_COLOURS_FROM} tracks on (auto)")
        sp.add_argument("--fps", type=positive("--fps"), default=None,
                        help="overlay frame rate (default: the input video's; 24 for a "
                        "frame folder)")

    d = add("demo", "synthetic video end to end, scored against its truth")
    d.add_argument("--out", default="ompp-demo", help="output folder")
    d.add_argument("--rrd", default=None, metavar="PATH", help="also write a Rerun recording")
    common(d)
    d.set_defaults(preset="demo")
    t = add("track", "track queries through a video file or frame folder")
    t.add_argument("input", help="video file or folder of frames")
    query_options(t, "rows t, x, y (zero-based frame, input pixels)")
    t.add_argument("--out", required=True, help="output .npz (tracks, occluded, queries)")
    t.add_argument("--work", default=None,
                   help="cache/checkpoint folder, resumable (default: OUT's name + _work)")
    t.add_argument("--overlay", default=None, metavar="MP4",
                   help="also write an H.264 mp4 of the tracks (occluded points hollow)")
    overlay_options(t)
    t.add_argument("--rrd", default=None, metavar="PATH", help="also write a Rerun recording")
    t.add_argument("--supervise", default=None, metavar="TRACKS.npz",
                   help="tracks of this video from another tracker, in ompp's output format "
                   "(tracks, occluded, queries), fitted as extra correspondences (weight: "
                   "--set loss.w_supervise=W)")
    common(t)
    e = add("eval", "score on a TAP-Vid-style or BADJA-style dataset folder")
    e.add_argument("dataset", help="folder of annotated clips, an official TAP-Vid pickle "
                   "(tapvid_davis.pkl, tapvid_rgb_stacking.pkl, a Kinetics part), or the name "
                   f"of one fetched by `ompp data` ({', '.join(sorted(ARCHIVES))})")
    e.add_argument("--tapvid-size", type=int, default=256, metavar="N",
                   help="a TAP-Vid pickle's videos are resized to N x N, as the benchmark "
                   "does (0: as stored)")
    e.add_argument("--mode", default="strided", choices=list(QUERY_MODES),
                   help="TAP-Vid query mode")
    e.add_argument("--work", default="ompp-eval-work", help="cache/checkpoint folder "
                   "(resumable)")
    e.add_argument("--out", default=None, metavar="FILE",
                   help="also write the table to FILE (.json: every metric; else text)")
    e.add_argument("--videos", default=None, help="comma-separated subset of video names")
    e.add_argument("--ablation", default="full", choices=ABLATIONS,
                   help="the paper's ablations")
    e.add_argument("--no-baseline", action="store_true", help="skip the chained-flow rows")
    e.add_argument("--truth", default=None, metavar="DIR",
                   help="score each video's first frames against the annotations of the "
                   "clip of the same name in DIR (e.g. davis_full against tapvid_davis_32f)")
    e.add_argument("--also-occlusion", nargs="*", default=[], metavar="TEST",
                   choices=choices(InferenceConfig, "occlusion"),
                   help="also score these occlusion tests on the same fits")
    many(e)
    common(e)
    st = add("settings", "print every setting of a preset (with --set and the other "
             "options applied) and its valid values")
    common(st)
    dl = add("data", "fetch a public data set (TAP-Vid) into the data folder")
    dl.add_argument("name", choices=sorted(ARCHIVES), help="the data set")
    dl.add_argument("--to", default=None, metavar="DIR", help="where to unpack it (default: "
                    "$OMPP_DATA, else the user cache folder ~/.cache/ompp/data)")
    dl.add_argument("--url", default=None, help="fetch from this address instead of the "
                    "published one (a mirror; file:// works)")
    dl.add_argument("--sha256", default=None, help="refuse the download unless its SHA-256 "
                    "is this")
    dl.add_argument("--from", dest="from_file", default=None, metavar="FILE.zip",
                    help="unpack an archive downloaded by hand")
    m = add("track-many", "track many videos, in parallel processes or on Ray")
    m.add_argument("inputs", nargs="+", help="video files or frame folders")
    query_options(m, "rows t, x, y for every video, or a folder of NAME.npy/.txt/.csv")
    m.add_argument("--out", required=True,
                   help="output folder: NAME.npz per video and its work folder NAME_work")
    m.add_argument("--overlay", action="store_true", help="also write NAME.mp4 per video")
    m.add_argument("--rrd", action="store_true", help="also write NAME.rrd per video")
    overlay_options(m)
    many(m)
    common(m)
    v = add("view", "open .rrd recordings in the Rerun viewer (several: compare them in its "
            "recording list)")
    v.add_argument("paths", nargs="+", metavar="PATH", help="the .rrd files")
    v.add_argument("--web", action="store_true", help="serve the web viewer instead")
    v.add_argument("--bind", default="127.0.0.1",
                   help="address the viewer's server listens on (127.0.0.1: this machine "
                   "only; 0.0.0.0 for every interface)")
    return p


def main(argv: list[str] | None = None) -> int:
    # before torch is imported, which reads it once (and worker processes inherit it)
    os.environ.setdefault("GOMP_SPINCOUNT", OMP_SPIN_COUNT)
    try:
        args = parser().parse_args(argv)
    except SystemExit as e:   # bad arguments (one line printed) or --help
        return int(e.code or 0)
    if getattr(args, "threads", None):
        import torch
        torch.set_num_threads(args.threads)
    try:
        return {"demo": cmd_demo, "track": cmd_track, "eval": cmd_eval, "data": cmd_data,
                "settings": cmd_settings,
                "track-many": cmd_track_many, "view": cmd_view}[args.command](args)
    except OmppInputError as e:
        print(f"ompp: error: {e}", file=sys.stderr)
        return 2
    except FitInterrupted as e:
        print(f"ompp: interrupted: {e}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("ompp: interrupted; finished preparation stages are kept: rerun the same "
              "command to resume", file=sys.stderr)
        return 130
    except FitError as e:
        print(f"ompp: error: the fit failed: {e}", file=sys.stderr)
        return 1
    except OSError as e:
        # disk full, a folder gone, permissions changed while running
        print(f"ompp: error: {os_error_advice(e)}", file=sys.stderr)
        return 1


def os_error_advice(e: OSError) -> str:
    """One line for a failed read or write during a run: what failed, where, and the advice
    that fits its cause (a full disk is not a file in the way)."""
    where = f" ({e.filename})" if e.filename else ""
    what = f"{e.strerror or e}{where}"
    kept = "finished stages and checkpoints are kept"
    if e.errno in (errno.ENOSPC, errno.EDQUOT):
        return f"{what}; {kept}: free the space and rerun to resume"
    if e.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return f"{what}; {kept}: make the folder writable (or give another path) and rerun"
    if e.errno in (errno.ENOTDIR, errno.EISDIR, errno.EEXIST):
        return (f"{what}: a path ompp writes is taken by a file where a folder belongs, or "
                f"the reverse; {kept}: move it and rerun")
    if e.errno == errno.ENOENT:
        return f"{what}: a file or folder went missing during the run; {kept}: rerun"
    return f"{what}; {kept}: rerun to resume"


if __name__ == "__main__":
    sys.exit(main())
