"""The whole-clip parts of ``fit_speed.py``: ``clip``, ``explore``, ``prefetch``, ``curve``
(and ``plot``), ``dense``, ``scene`` and ``length`` (see its docstring)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

# short OpenMP spin: torch's idle OpenMP worker would otherwise hold the second core while
# the compiled kernels' second thread wants it (set before torch loads OpenMP)
os.environ.setdefault("GOMP_SPINCOUNT", "30000")

import torch  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from ompp.config import preset, with_fields, with_iterations  # noqa: E402

from benchmarks.speed.timing import PEAK, disk_mb  # noqa: E402
from benchmarks.speed.step_parts import step_by_length  # noqa: E402


CLIP = "blackswan"
"""The clip of ``clip`` and ``dense``."""


CLIP_RUN = PEAK + r"""
import json, sys, time
import torch
torch.set_num_threads(1)
from ompp.config import preset
from ompp.evaluation.evaluate import evaluate_video
from ompp.common.options import RunOptions
from ompp.evaluation.options import EvalOptions
rows = evaluate_video(sys.argv[1], preset(sys.argv[3]), "strided", sys.argv[2],
                      EvalOptions(baseline=False, run=RunOptions(log=lambda m: None)))
r = rows["ompp"].as_dict()
r["peak_rss_mb"] = peak_mb()
print("RESULT", json.dumps(r))
"""


def clip_time(data: Path, work: Path, name: str = "cpu", folder: str = "clip") -> dict:
    """Prepare, fit and track ``CLIP`` with preset ``name`` in a fresh one-thread process,
    in ``work / folder`` (a scene already prepared there is reused: prep 0 s)."""
    clip = data / "tapvid_davis_32f" / CLIP
    env = dict(os.environ, OMP_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", CLIP_RUN, str(clip), str(work / folder), name],
                         capture_output=True, text=True, env=env, cwd=REPO, check=True).stdout
    r = json.loads(out.split("RESULT", 1)[1])
    r["scene_mb"] = disk_mb(work / folder / "scene")
    r["clip"], r["preset"] = CLIP, name
    print(f"[{folder}] {CLIP}, {name} preset, one core: prep {r['prep_seconds']:.0f} s, fit "
          f"{r['fit_seconds']:.0f} s, track {r['track_seconds']:.1f} s, total "
          f"{r['seconds']:.0f} s; AJ {r['AJ']:.1f}; peak memory {r['peak_rss_mb']:.0f} MB; "
          f"scene {r['scene_mb']:.0f} MB")
    return r


CURVE_CLIPS = ("blackswan", "soapbox", "dogs-jump")
"""The curve's clips: two the fit gets right and one with fast motion."""


def explore_time(data: Path, work: Path, rounds: int = 2) -> dict:
    """The ``explore`` preset as notebook 06's controls use it: its first fit of ``CLIP``
    (prepare included), then a refit with the scene prepared (a tweak: the fit's
    checkpoint removed, the scene kept), ``rounds`` times; each a fresh one-thread
    process."""
    import shutil
    shutil.rmtree(work / "explore", ignore_errors=True)   # the first run prepares too
    first = clip_time(data, work, "explore", "explore")
    tweaks = []
    for _ in range(rounds):
        shutil.rmtree(work / "explore" / "fit", ignore_errors=True)
        tweaks.append(clip_time(data, work, "explore", "explore"))
    return dict(first=first, tweaks=tweaks)


def prefetch_speed(data: Path, work: Path, steps: int = 40, rounds: int = 3) -> dict:
    """What drawing the next batch during the step saves: the ``cpu`` preset's batch draw
    on ``CLIP``'s prepared scene (median of 30), and fits of ``steps`` steps with
    ``train.prefetch`` on and off, taken in turn ``rounds`` times, one torch thread."""
    import numpy as np
    from data_prep.scene import Scene
    from ompp.fit.sampler import CorrespondenceSampler
    from ompp.common.options import RunOptions
    from ompp.fit.training import fit
    torch.set_num_threads(1)
    # the cpu preset's scene (explore prepares the same one)
    found = [work / f / "scene" for f in ("clip", "explore") if (work / f / "scene").exists()]
    if not found:
        clip_time(data, work, "explore", "explore")
    scene = Scene(found[0] if found else work / "explore" / "scene")
    cfg = preset("cpu")
    sampler = CorrespondenceSampler(scene, cfg.train, seed=0)
    draws = []
    for k in range(32):
        t0 = time.perf_counter()
        sampler.sample(cfg.train.iterations // 2 + k)   # past the curriculum's start
        draws.append(time.perf_counter() - t0)
    draw_ms = 1e3 * float(np.median(draws[2:]))
    seconds = {False: [], True: []}
    for _ in range(rounds):
        for on in (False, True):
            c = with_fields(with_iterations(cfg, steps), {"train.prefetch": on})
            res = fit(scene, c, None, RunOptions(log=lambda m: None))
            seconds[on].append(res.seconds)
    off, on = (float(np.median(seconds[k])) for k in (False, True))
    print(f"[prefetch] {CLIP}, cpu batch: draw {draw_ms:.1f} ms; {steps} steps without the "
          f"draw ahead {off:.1f} s, with it {on:.1f} s (x{off / on:.2f})")
    return dict(draw_ms=draw_ms, steps=steps, off_s=off, on_s=on, speedup=off / on)


def curve_series() -> dict[str, tuple]:
    """The curve's series: label -> (config, step counts). Today's ``cpu`` preset, its
    schedules scaled to each step count, beside the same with both learning rates doubled
    at 1,200 steps (the lever that halves the steps with the least loss on a first try,
    benchmarks/results/time_to_accuracy/measurements.md)."""
    cpu = preset("cpu")
    faster = with_fields(cpu, {"train.lr_deform": 2 * cpu.train.lr_deform,
                               "train.lr_depth": 2 * cpu.train.lr_depth})
    return {"cpu": (cpu, (600, 1200, 2400)), "cpu, learning rates x2": (faster, (1200,))}


def aj_curve(data: Path, work: Path, series: dict[str, tuple] | None = None) -> dict:
    """AJ against prepare + fit + track seconds for each series at each of its step counts
    on ``CURVE_CLIPS``, the clips in two worker processes of one thread each (so the
    seconds of one point are measured beside another's, as on any loaded machine)."""
    from ompp.common.options import RunOptions
    from ompp.evaluation.evaluate import evaluate_variants
    from ompp.evaluation.options import EvalOptions
    series = series or curve_series()
    variants = {f"{label} {n}": with_iterations(cfg, n)
                for label, (cfg, steps) in series.items() for n in steps}
    folders = [data / "tapvid_davis_32f" / c for c in CURVE_CLIPS]
    res = evaluate_variants(folders, variants, work / "curve", "strided", EvalOptions(
        workers=2, threads=1, baseline=False,
        run=RunOptions(log=lambda m: print(m, flush=True))))
    out = {}
    for clip, rows in res.items():
        prep = {}   # preparation seconds of the run that prepared each scene
        for label, (cfg, steps) in series.items():
            key = cfg.fingerprint("prep", "camera")
            prep[key] = max(prep.get(key, 0.0),
                            *(rows[f"{label} {n}"].get("prep_seconds", 0.0) for n in steps))
        out[clip] = {label: [dict(steps=n, AJ=rows[f"{label} {n}"].AJ,
                                  delta_avg=rows[f"{label} {n}"].delta_avg,
                                  OA=rows[f"{label} {n}"].OA,
                                  seconds=prep[cfg.fingerprint("prep", "camera")]
                                  + rows[f"{label} {n}"].get("fit_seconds")
                                  + rows[f"{label} {n}"].get("track_seconds"))
                             for n in steps]
                     for label, (cfg, steps) in series.items()}
        for label, pts in out[clip].items():
            for p in pts:
                print(f"[curve] {clip} {label} {p['steps']:5d} steps: AJ {p['AJ']:.1f} in "
                      f"{p['seconds']:.0f} s")
    plot_curve(out, REPO / "docs" / "fit_speed_aj_vs_time.png")
    return out


def plot_curve(curve: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.5))
    styles = ["o-", "s--", "^:"]
    for c, (clip, series) in enumerate(curve.items()):
        if isinstance(series, list):   # a JSON from before the curve had series
            series = {"cpu": series}
        for k, (label, pts) in enumerate(series.items()):
            ax.plot([p["seconds"] for p in pts], [p["AJ"] for p in pts], styles[k % 3],
                    color=f"C{c}", label=f"{clip}, {label}")
            for p in pts:
                ax.annotate(str(p["steps"]), (p["seconds"], p["AJ"]),
                            textcoords="offset points", xytext=(4, -10), fontsize=7)
    ax.set_xlabel("prepare + fit + track, seconds on one core")
    ax.set_ylabel("AJ (strided)")
    ax.set_title("AJ against time to it (labels: steps; schedules scaled)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"[curve] plot: {path}")


def dense_speed(work: Path, threads=(1, 2)) -> list[dict]:
    from data_prep.scene import Scene
    from ompp.tracking.inference import track
    from ompp.tracking.queries import dense_queries
    from ompp.model.tracker import TrackerModel
    cfg = preset("cpu")
    scene_dir = work / "clip" / "scene"
    if scene_dir.exists():
        scene = Scene(scene_dir)
        model = TrackerModel(torch.from_numpy(scene.depth()), cfg, seed=cfg.train.seed)
        ckpt = work / "clip" / "fit" / "checkpoint.pt"
        if ckpt.exists():
            model.load_state_dict(torch.load(ckpt, weights_only=False)["model"])
        n, (w, h) = scene.n_frames, scene.size
    else:
        n, w, h = 32, 854, 480
        model = TrackerModel(torch.ones(n, h, w), cfg, seed=cfg.train.seed)
    q = dense_queries(n // 2, w, h)
    out = []
    for th in threads:
        torch.set_num_threads(th)
        t0 = time.perf_counter()
        track(model, q, cfg.inference)
        dt = time.perf_counter() - t0
        r = dict(threads=th, points=len(q), frames=n, seconds=dt,
                 point_frames_per_s=len(q) * n / dt)
        print(f"[dense] {len(q)} pixels x {n} frames, {th} thread(s): {dt:.1f} s "
              f"({r['point_frames_per_s']:.0f} point-frames/s)", flush=True)
        out.append(r)
    torch.set_num_threads(1)
    return out


SCENE_RUN = PEAK + r"""
import sys, time
import torch
torch.set_num_threads(1)
from ompp.config import preset
from data_prep.prepare import prepare_scene
t = time.perf_counter()
prepare_scene(sys.argv[1], sys.argv[2], preset("cpu").prep, log=lambda m: None)
print("RESULT", time.perf_counter() - t, peak_mb())
"""


def long_scene(data: Path, work: Path) -> dict:
    frames = data / "davis_full" / "parkour" / "frames"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", SCENE_RUN, str(frames), str(work / "long")],
                         capture_output=True, text=True, env=env, cwd=REPO, check=True).stdout
    secs, rss = out.split("RESULT", 1)[1].split()
    r = dict(frames=100, prep_seconds=float(secs), peak_rss_mb=float(rss),
             scene_mb=disk_mb(work / "long"))
    print(f"[scene] parkour, 100 frames: prep {r['prep_seconds']:.0f} s, peak memory "
          f"{r['peak_rss_mb']:.0f} MB, scene {r['scene_mb']:.0f} MB")
    return r


FIT_PROBE_STEPS = 120
"""Steps per 32 frames that ``length`` runs and times (the preset runs 2,400)."""


LENGTH_RUN = PEAK + r"""
import json, sys, time
import numpy as np
import torch
torch.set_num_threads(1)
from data_prep.prepare import prepare_scene
from ompp.config import for_frames, preset, with_iterations
from ompp.tracking.inference import track
from ompp.tracking.queries import grid_queries
from ompp.common.options import RunOptions
from ompp.fit.training import fit
frames, work, probe = sys.argv[1], sys.argv[2], int(sys.argv[3])
cfg = preset("cpu")
t = time.perf_counter()
scene = prepare_scene(frames, work + "/scene", cfg.prep, log=lambda m: None)
prep = time.perf_counter() - t
n = scene.n_frames
short = with_iterations(cfg, probe)
steps = for_frames(short, n).train.iterations
t = time.perf_counter()
result = fit(scene, short, work + "/fit", RunOptions(log=lambda m: None))
fit_s = time.perf_counter() - t
q = grid_queries(0, scene.size, 1000)
t = time.perf_counter()
track(result.model, q, cfg.inference)
track_s = time.perf_counter() - t
print("RESULT", json.dumps(dict(frames=n, prep_seconds=prep, probe_steps=steps,
      probe_fit_seconds=fit_s, preset_steps=for_frames(cfg, n).train.iterations,
      track_seconds=track_s, queries=len(q), peak_rss_mb=peak_mb())))
"""


LONG_VIDEOS = (("davis_full", "parkour"), ("badja_dev", "bear"))


def track_by_length(runs: list[Path], rounds: int = 3) -> list[float]:
    """Milliseconds per frame of tracking a 1,000-query grid through every frame with the
    fitted model of each of ``runs`` (``length``'s work folders), the runs taken in turn in
    this one process (the best of ``rounds``): the tracking cost against the length, free
    of the load that separate runs meet."""
    from data_prep.scene import Scene
    from ompp.tracking.inference import track
    from ompp.model.tracker import TrackerModel
    from ompp.tracking.queries import grid_queries
    torch.set_num_threads(1)
    cfg = preset("cpu")
    jobs = []
    for run in runs:
        scene = Scene(run / "scene")
        model = TrackerModel(torch.from_numpy(scene.depth()), cfg, seed=cfg.train.seed)
        model.load_state_dict(torch.load(run / "fit" / "checkpoint.pt",
                                         weights_only=False)["model"])
        jobs.append((model, grid_queries(0, scene.size, 1000), scene.n_frames))
    best = [float("inf")] * len(jobs)
    for _ in range(rounds + 1):   # the first round warms up
        for k, (model, q, n) in enumerate(jobs):
            t0 = time.perf_counter()
            track(model, q, cfg.inference)
            best[k] = min(best[k], 1e3 * (time.perf_counter() - t0) / n)
    return best


def length_cost(data: Path, work: Path) -> dict:
    by_frames = step_by_length()
    out = []
    env = dict(os.environ, OMP_NUM_THREADS="1")
    for dataset, name in LONG_VIDEOS:
        frames = data / dataset / name / "frames"
        if not frames.is_dir():
            print(f"[length] skipping {dataset}/{name}: no {frames}")
            continue
        short = work / "length" / f"{name}-32-frames"
        short.mkdir(parents=True, exist_ok=True)
        for f in sorted(frames.iterdir())[:32]:   # the first 32 frames, as links
            if not (short / f.name).exists():
                (short / f.name).symlink_to(f.resolve())
        rows = []
        for src, tag in ((short, "32"), (frames, "all")):
            run = work / "length" / f"{name}-{tag}"
            res = subprocess.run([sys.executable, "-c", LENGTH_RUN, str(src), str(run),
                                  str(FIT_PROBE_STEPS)], capture_output=True, text=True,
                                 env=env, cwd=REPO)
            if res.returncode:
                raise RuntimeError(f"length run {name} {tag} failed:\n{res.stderr[-3000:]}")
            r = json.loads(res.stdout.split("RESULT", 1)[1])
            r["scene_mb"] = disk_mb(run / "scene")
            n = r["frames"]
            per_step = r["probe_fit_seconds"] / r["probe_steps"]
            r.update(video=f"{dataset}/{name}", fit_seconds_per_step=per_step,
                     preset_fit_seconds=per_step * r["preset_steps"])
            r["per_frame"] = dict(prep_s=r["prep_seconds"] / n,
                                  fit_s=r["preset_fit_seconds"] / n,
                                  track_ms=1e3 * r["track_seconds"] / n,
                                  peak_rss_mb=r["peak_rss_mb"] / n, scene_mb=r["scene_mb"] / n)
            pf = r["per_frame"]
            print(f"[length] {dataset}/{name}, {n} frames: per frame prep {pf['prep_s']:.2f} s, "
                  f"fit {pf['fit_s']:.2f} s ({1e3 * per_step:.0f} ms x {r['preset_steps']} "
                  f"steps), track {pf['track_ms']:.1f} ms ({r['queries']} queries), peak "
                  f"memory {pf['peak_rss_mb']:.1f} MB, scene {pf['scene_mb']:.1f} MB",
                  flush=True)
            rows.append(r)
        side = track_by_length([work / "length" / f"{name}-{tag}" for tag in ("32", "all")])
        for r, ms in zip(rows, side):
            r["per_frame"]["track_ms_side_by_side"] = ms
        print(f"[length] {name}: tracking per frame side by side in one process: "
              f"{side[0]:.1f} ms at {rows[0]['frames']} frames, {side[1]:.1f} ms at "
              f"{rows[1]['frames']}", flush=True)
        a, b = (x["per_frame"] for x in rows[-2:])
        print(f"[length] {name}: per frame, {rows[-1]['frames']} frames / 32 frames: " + ", ".join(
            f"{k} x{b[k] / a[k]:.2f}" for k in a))
        out += rows
    return dict(step_ms_by_frames=by_frames, videos=out)
