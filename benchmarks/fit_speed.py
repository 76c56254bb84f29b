"""How fast ompp fits and tracks on this machine: prints the figures and writes them to JSON.

    python benchmarks/fit_speed.py
        [--parts step,fixed,changes,block,half-batch,threads,roofline,loop-mlp,sparse-adam,
                 touched,clip,explore,prefetch,curve,dense,scene,length,sizes]
        [--out FILE] [--device cpu|cuda] [--data DIR]

Parts (each adds its entry to the JSON; run them together or one at a time):

- ``step``: correspondences per second of one full training step (depth lookups,
  unprojection, T_i, T_j inverse, projection, every loss term, backward, Adam step) of the
  ``cpu`` preset's model on a 32-frame 854x480 video, batches of 4k, 16k and 98k
  correspondences, with 1 and 2 threads, for the fast path and the reference path
  (``DeformConfig.impl``), measured alternately in this one process; the ratio is the
  target's figure. With ``--device cuda`` the same on the GPU.
- ``fixed``: the cost per step that does not depend on the batch: the fast path's step at
  batches of 256 to 16k on one thread, the intercept of a straight line through them, and
  a profile of the 256-point step (its operations by self time), which shows what the
  fixed cost is made of.
- ``changes``: each of issue 23's changes to the fast path off and on, side by side.
- ``block``: each coupling block in one compiled pass forward and one backward
  (``ompp.model.fast.kernels.block_forward``, on with ``OMPP_BLOCK_KERNEL=1``) against the
  per-operation fast path, at 16k and 98k, 1 and 2 threads, taken in turn.
- ``half-batch``: the ``cpu`` step at its largest batch and at half the points per pair,
  taken in turn (what halving ``train.points_per_pair`` saves a step).
- ``sparse-adam``: ``roofline.sparse_adam``: ``torch.optim.SparseAdam`` over the grids' and
  depth maps' touched rows against the fused dense Adam, for one real step's gradients.
- ``threads``: what two threads speed up: the 16k step profiled at 1 and 2 threads,
  each operation's time at both.
- ``roofline``: ``benchmarks/roofline.py``'s table: each part of the 16k step against the
  machine's limit that binds it.
- ``loop-mlp``: the block MLP's arithmetic as compiled loops over points (plain, tiled,
  in blocks of 4 points) against batched products: what a fused coupling-block kernel
  would run at.
- ``touched``: the share of parameters a ``cpu`` batch gives a gradient, on the model the
  ``explore`` part fitted (what a lazy Adam could skip).
- ``explore``: the ``explore`` preset on ``CLIP`` as notebook 06's controls use it: the
  first run (prepare, fit, track) and refits on the prepared scene, each in a fresh
  one-thread process.
- ``prefetch``: the batch draw's time, and short fits with ``train.prefetch`` off and on
  taken in turn.
- ``clip``: prepare, fit and track one 32-frame 480p TAP-Vid-DAVIS clip with the ``cpu``
  preset on one core (a fresh process, so its peak memory is its own): seconds per stage,
  AJ, peak resident memory and the scene folder's size.
- ``curve``: AJ against wall-clock time on three clips (``CURVE_CLIPS``) for the ``cpu``
  preset and a variant (``curve_series``) at several step counts (schedules scaled with
  ``with_iterations``), the clips in two worker processes of one thread each; a plot goes
  to docs/fit_speed_aj_vs_time.png.
- ``dense``: every pixel of one 480p frame tracked through all 32 frames (fitted model of
  the ``clip`` part when there is one, else a fresh one): point-frames per second, 1 and 2
  threads.
- ``scene``: preparation time, peak memory and scene size of the 100-frame
  davis_full/parkour.
- ``length``: cost per frame at the ``cpu`` preset's settings for a long video and its
  first 32 frames (davis_full/parkour, 100 frames, and badja_dev/bear, 82), each in a
  fresh one-thread process: preparation seconds, fit seconds (``FIT_PROBE_STEPS`` steps
  per 32 frames are run and timed; the preset's fit is that time per step times its steps,
  ``train.budget_frames`` scaling them with the length), tracking seconds of a fixed query
  grid through every frame (also side by side in this process), peak memory and the
  scene folder's size, each per frame.
- ``sizes``: one ``cpu`` training step (16k correspondences, one thread) of each of
  ``MODEL_SIZES`` (wider block MLPs, more blocks, finer spatial grids, a temporal node per
  frame, the three that were fitted, all four), taken in turn: what issue 40's larger
  deformations cost a step.
- ``plot``: redraw the curve's plot from the JSON.

Thread counts are set here, not inherited: speed on this shared 2-core machine is compared
as ratios measured side by side, never across runs.
"""

from __future__ import annotations

import argparse
import functools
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

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from ompp.config import preset, with_fields, with_iterations  # noqa: E402
from ompp.evaluation.datasets import DATA_ENV, data_root  # noqa: E402

CLIP = "blackswan"
"""The clip of ``clip`` and ``dense``."""


def _step_timer(cfg, device: str, n_frames: int = 32):
    """A fresh model of ``cfg`` and a function that runs one full training step on a batch
    of n random correspondences (two batches alternate) and returns its seconds; the
    model is the function's ``model``."""
    from ompp.model.tracker import TrackerModel
    from ompp.fit.sampler import Batch
    from ompp.fit.objective import loss_terms
    from ompp.fit.optimiser import build_optimiser
    gen = torch.Generator().manual_seed(0)
    prior = 1.0 + 0.3 * torch.rand(n_frames, 480, 854, generator=gen)
    from ompp.model.backend import choose_backend
    model = TrackerModel(prior, cfg, seed=cfg.train.seed,
                         backend=choose_backend(cfg.deform, device)).to(device)
    opt, _ = build_optimiser(model, cfg)
    batches: dict[int, list] = {}

    def batch(n):
        t_src, t_dst = (torch.randint(0, n_frames, (n,), generator=gen) for _ in range(2))
        xy = torch.rand(n, 2, generator=gen) * torch.tensor([853.0, 479.0])
        return Batch(t_src, xy, t_dst, xy + 3 * torch.randn(n, 2, generator=gen),
                     torch.ones(n), torch.rand(n, generator=gen) < 0.3,
                     torch.ones(n, dtype=torch.bool)).to(device)

    def step(n: int, k: int) -> float:
        if n not in batches:
            batches[n] = [batch(n) for _ in range(2)]
        t0 = time.perf_counter()
        terms = loss_terms(model, batches[n][k % 2], cfg.loss, 300)
        opt.zero_grad(set_to_none=True)
        terms.total.backward()
        opt.step()
        if device != "cpu":
            torch.cuda.synchronize()
        return time.perf_counter() - t0
    step.model = model   # for the roofline's work counts
    return step


def _medians_in_turn(runs: dict, rounds: int, warm_up: int = 2) -> dict:
    """{key: median seconds} of ``runs`` ({key: f(k) -> seconds of one step}), taken in
    turn for ``warm_up + rounds`` rounds, the first ``warm_up`` left out: the machine's load
    falls on every key alike."""
    import numpy as np
    times: dict = {key: [] for key in runs}
    for k in range(warm_up + rounds):
        for key, run in runs.items():
            dt = run(k)
            if k >= warm_up:
                times[key].append(dt)
    return {key: float(np.median(v)) for key, v in times.items()}


def fixed_cost(device: str, sizes=(256, 1024, 4096, 16384), rounds: int = 8) -> dict:
    """Fast-path step seconds at each batch size (median of ``rounds``, the sizes taken in
    turn so that the machine's load falls on all alike), the line through them, and the
    256-point step's profile."""
    import numpy as np
    torch.set_num_threads(1)
    step = _step_timer(preset("cpu"), device)
    med = _medians_in_turn({n: (lambda k, n=n: step(n, k)) for n in sizes}, rounds)
    slope, intercept = np.polyfit(list(med), list(med.values()), 1)
    for n in sizes:
        print(f"[fixed] batch {n:6d}: {1e3 * med[n]:7.1f} ms per step")
    print(f"[fixed] line through them: {1e3 * intercept:.1f} ms + {1e6 * slope:.2f} us per "
          "correspondence")
    from torch.profiler import profile
    with profile() as prof:
        for k in range(5):
            step(sizes[0], k)
    rows = sorted(prof.key_averages(), key=lambda e: -e.self_cpu_time_total)
    total = sum(e.self_cpu_time_total for e in rows)
    top = [dict(op=e.key, ms_per_step=e.self_cpu_time_total / 5e3,
                share=e.self_cpu_time_total / total) for e in rows[:12]]
    print(f"[fixed] profile of the {sizes[0]}-point step, by self time:")
    for r in top:
        print(f"[fixed]   {r['op'][:40]:40s} {r['ms_per_step']:6.2f} ms  {100 * r['share']:4.1f}%")
    return dict(device=device, ms_per_step={str(n): 1e3 * v for n, v in med.items()},
                fixed_ms=1e3 * intercept, us_per_correspondence=1e6 * slope,
                profile_256=top)


def change_ratios(rounds: int = 14) -> list[dict]:
    """Each of issue 23's changes to the fast path switched off and on in this one process,
    the two models' steps taken in turn (one thread): the step's seconds either way.

    - direct lookups (``ompp.model.bijections.DIRECT_LOOKUPS_PER_NODE``, 0 projects every level)
      at batches of 256 and 1,024;
    - the compiled depth-map sampling (``ompp.model.fast.sampling_ops.sample_maps``; off: the
      reference's ``sample_frames``) at 16,384.
    """
    import ompp.model.bijections as bij
    import ompp.model.depth_maps as dm
    import ompp.model.fast.sampling_ops as so
    torch.set_num_threads(1)
    on_direct, on_sample = bij.DIRECT_LOOKUPS_PER_NODE, dm.sample_maps
    cases = [("direct lookups", n, lambda on: setattr(bij, "DIRECT_LOOKUPS_PER_NODE",
                                                      on_direct if on else 0.0))
             for n in (256, 1024)]
    cases.append(("compiled depth sampling", 16384,
                  lambda on: setattr(dm, "sample_maps", on_sample if on else (
                      lambda maps, t, xy, w, h, compiled: so.sample_frames(maps, t, xy, w, h)))))
    out = []
    try:
        for name, n, switch in cases:
            steps = {on: _step_timer(preset("cpu"), "cpu") for on in (False, True)}

            def timed(on, k, n=n, switch=switch, steps=steps):
                switch(on)
                return steps[on](n, k)
            med = _medians_in_turn({on: functools.partial(timed, on) for on in (False, True)},
                                   rounds)
            off_ms, on_ms = 1e3 * med[False], 1e3 * med[True]
            print(f"[changes] {name}, batch {n}: off {off_ms:.1f} ms, on {on_ms:.1f} ms per "
                  f"step (x{off_ms / on_ms:.2f})", flush=True)
            out.append(dict(change=name, batch=n, off_ms=off_ms, on_ms=on_ms,
                            speedup=off_ms / on_ms))
    finally:
        bij.DIRECT_LOOKUPS_PER_NODE, dm.sample_maps = on_direct, on_sample
    return out


def block_ratio(sizes=(16384, 98304), threads=(1, 2), rounds: int = 6) -> list[dict]:
    """The coupling block in one compiled pass each way (``kernels.block_forward``, the
    ``fast/numba-block`` backend, ``deform.block_kernel``) against the per-operation fast
    path, two models of the same parameters stepped in turn in this process: seconds per
    step either way."""
    out = []
    try:
        for th in threads:
            torch.set_num_threads(th)
            for n in sizes:
                steps = {on: _step_timer(with_fields(preset("cpu"), {"deform.block_kernel": on}),
                                         "cpu") for on in (False, True)}
                med = _medians_in_turn({on: functools.partial(steps[on], n) for on in
                                        (False, True)},
                                       rounds if n <= 16384 else max(2, rounds // 2))
                ops_ms, block_ms = 1e3 * med[False], 1e3 * med[True]
                print(f"[block] threads {th} batch {n}: per operation {ops_ms:.1f} ms, one pass "
                      f"per block {block_ms:.1f} ms per step (x{ops_ms / block_ms:.2f})",
                      flush=True)
                out.append(dict(threads=th, batch=n, ops_ms=ops_ms, block_ms=block_ms,
                                speedup=ops_ms / block_ms))
    finally:
        torch.set_num_threads(1)
    return out


def half_batch_step(rounds: int = 8) -> dict:
    """The ``cpu`` step at its largest batch (``sampler.max_batch``) and at the batch with
    half the points per pair, one model, the two taken in turn (one thread)."""
    from ompp.fit.sampler import max_batch
    torch.set_num_threads(1)
    cpu = preset("cpu")
    full = max_batch(cpu.train)
    half = max_batch(with_fields(cpu, {"train.points_per_pair": cpu.train.points_per_pair // 2
                                       }).train)
    step = _step_timer(cpu, "cpu")
    med = _medians_in_turn({n: functools.partial(step, n) for n in (full, half)}, rounds)
    print(f"[half-batch] step at {full}: {1e3 * med[full]:.1f} ms, at {half}: "
          f"{1e3 * med[half]:.1f} ms, x{med[full] / med[half]:.2f}")
    return dict(full=full, half=half, full_ms=1e3 * med[full], half_ms=1e3 * med[half],
                speedup=med[full] / med[half])


def thread_profile(n: int = 16384, steps: int = 6) -> dict:
    """What two threads speed up: the fast path's step at batch ``n`` profiled with 1 and
    with 2 threads, one model, the thread counts taken in turn; each operation's self time
    at both counts. An operation that keeps its time at 2 threads runs on one of them
    (torch splits elementwise work only above 32,768 elements; numba's kernels split
    the points between threads in ``ompp.model.fast.kernels``)."""
    from torch.profiler import profile
    step = _step_timer(preset("cpu"), "cpu")
    totals: dict[int, dict[str, float]] = {1: {}, 2: {}}
    wall = {1: 0.0, 2: 0.0}
    for k in range(4):   # warm-up at both counts
        torch.set_num_threads(1 + k % 2)
        step(n, k)
    for rnd in range(2):
        for th in (1, 2):
            torch.set_num_threads(th)
            with profile() as prof:
                for k in range(steps // 2):
                    wall[th] += step(n, k)
            for e in prof.key_averages():
                totals[th][e.key] = totals[th].get(e.key, 0.0) + e.self_cpu_time_total
    torch.set_num_threads(1)
    per = steps * 1e3   # microseconds over all steps -> ms per step
    keys = sorted(totals[1], key=lambda key: -totals[1][key])[:14]
    rows = [dict(op=key, ms_1=totals[1][key] / per, ms_2=totals[2].get(key, 0.0) / per)
            for key in keys]
    ratio = wall[1] / wall[2]
    print(f"[threads] batch {n}: {1e3 * wall[1] / steps:.0f} ms per step with 1 thread, "
          f"{1e3 * wall[2] / steps:.0f} ms with 2 (x{ratio:.2f}; under the profiler)")
    for r in rows:
        print(f"[threads]   {r['op'][:40]:40s} 1 thread {r['ms_1']:6.1f} ms, 2 threads "
              f"{r['ms_2']:6.1f} ms")
    return dict(batch=n, ms_per_step_1=1e3 * wall[1] / steps,
                ms_per_step_2=1e3 * wall[2] / steps, speedup=ratio, ops=rows)


def step_speed(device: str, sizes=(4096, 16384, 98304), threads=(1, 2)) -> list[dict]:
    base = preset("cpu")
    settings = {"fast": {}, "reference": {"deform.impl": "reference"},
                "fast_torch": {"deform.kernels": "torch"}}
    out = []
    for th in threads:
        torch.set_num_threads(th)
        for n in sizes:
            row = dict(device=device, threads=th, batch=n)
            # the fast path without its compiled kernels (torch operations), at one size
            variants = ["fast", "reference"] + (["fast_torch"] if n == 16384 and th == 1
                                                and device == "cpu" else [])
            for impl in variants:
                step = _step_timer(with_fields(base, settings[impl]), device)
                reps = max(3, int(4e5 // n)) if device == "cpu" else 20
                dt = sum(step(n, k) for k in range(reps + 2)[2:]) / reps   # 2 warm-up steps
                row[impl] = dict(ms_per_step=1e3 * dt, corr_per_s=n / dt)
            row["speedup"] = row["fast"]["corr_per_s"] / row["reference"]["corr_per_s"]
            print(f"[step] {device} threads {th} batch {n:6d}: "
                  f"fast {row['fast']['corr_per_s']:9.0f} corr/s, "
                  f"reference {row['reference']['corr_per_s']:9.0f} corr/s, "
                  f"x{row['speedup']:.2f}" + (
                      f"; fast without numba {row['fast_torch']['corr_per_s']:.0f} corr/s"
                      if "fast_torch" in row else ""), flush=True)
            out.append(row)
    torch.set_num_threads(1)
    for th in threads[1:]:   # thread scaling of the fast path
        for n in sizes:
            one = next(r for r in out if r["threads"] == 1 and r["batch"] == n)
            more = next(r for r in out if r["threads"] == th and r["batch"] == n)
            print(f"[step] fast, {th} threads / 1 thread at batch {n}: "
                  f"x{more['fast']['corr_per_s'] / one['fast']['corr_per_s']:.2f}")
    return out


# peak memory as VmHWM of the child's own address space: ru_maxrss would carry over the
# peak of the benchmark process it was forked from
PEAK = r"""
def peak_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
"""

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


def disk_mb(folder: Path) -> float:
    return sum(f.stat().st_size for f in folder.rglob("*") if f.is_file()) / 2 ** 20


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
    benchmarks/results/issue23.md)."""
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


MODEL_SIZES = {
    "cpu": {},
    "hidden x2": {"deform.hidden": (112, 56)},
    "10 blocks": {"deform.n_blocks": 10},
    "spatial (24, 192)": {"grids.spatial_resolutions": (24, 192)},
    "temporal per frame": {"grids.temporal_per_frame": True},
    "wide, fine, per frame": {"deform.hidden": (112, 56),
                              "grids.spatial_resolutions": (24, 192),
                              "grids.temporal_per_frame": True},
    "all four": {"deform.hidden": (112, 56), "deform.n_blocks": 10,
                 "grids.spatial_resolutions": (24, 192), "grids.temporal_per_frame": True},
}
"""Issue 40's rung 1: the deformation's sizes, one at a time, and all of them together."""


def size_cost(n: int = 16384, rounds: int = 8) -> dict:
    """Milliseconds of one ``cpu`` training step (its batch, one thread, a 32-frame model)
    at each of ``MODEL_SIZES``, taken in turn in this one process, and each one's
    parameter count: what a larger deformation costs a step."""
    torch.set_num_threads(1)
    steps = {k: _step_timer(with_fields(preset("cpu"), v), "cpu") for k, v in MODEL_SIZES.items()}
    med = _medians_in_turn({k: functools.partial(steps[k], n) for k in steps}, rounds)
    out = {}
    for k in steps:
        n_par = sum(q.numel() for q in steps[k].model.deform.parameters())
        out[k] = {"ms": 1e3 * med[k], "ratio": med[k] / med["cpu"], "deform_params": n_par}
        print(f"[sizes] {k:20s} step {1e3 * med[k]:6.0f} ms  x{med[k] / med['cpu']:.2f}  "
              f"deformation {n_par:,} parameters", flush=True)
    return out


def step_by_length(lengths=(32, 100), n: int = 16384, rounds: int = 8) -> dict:
    """Seconds of one training step (the preset's batch) of a model of each video length,
    the lengths taken in turn in this one process: the fit's cost per step against the
    length, free of the load that separate runs meet (the fit of a video of T frames runs
    T / 32 times the steps with ``train.budget_frames``)."""
    torch.set_num_threads(1)
    cfg = preset("cpu")
    steps = {t: _step_timer(cfg, "cpu", t) for t in lengths}
    med = _medians_in_turn({t: functools.partial(steps[t], n) for t in lengths}, rounds)
    for t in lengths:
        print(f"[length] step of a {t}-frame model, batch {n}: {1e3 * med[t]:.0f} ms "
              f"(x{med[t] / med[lengths[0]]:.2f} the {lengths[0]}-frame step)", flush=True)
    return {str(t): 1e3 * v for t, v in med.items()}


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


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--parts", default="step,clip,curve,dense,scene")
    p.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "fit_speed.json"))
    p.add_argument("--work", default="/tmp/ompp-fit-speed")
    p.add_argument("--device", default="cpu")
    p.add_argument("--data", default=None, help=f"data folder (default ${DATA_ENV} or "
                   "../shared/data)")
    args = p.parse_args()
    parts = args.parts.split(",")
    data = Path(args.data) if args.data else data_root()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    out_path = Path(args.out)
    results = json.loads(out_path.read_text()) if out_path.exists() else {}
    results["machine"] = dict(cpu=os.cpu_count(), torch=torch.__version__,
                              date=time.strftime("%Y-%m-%d"))
    needs_data = {"clip", "curve", "scene", "length", "explore", "prefetch",
                  "touched"} & set(parts)
    if needs_data and not (data / "tapvid_davis_32f").is_dir():
        print(f"skipping {sorted(needs_data)}: no TAP-Vid-DAVIS clips under {data}")
        parts = [x for x in parts if x not in needs_data]
    if "step" in parts:
        results[f"step_{args.device}"] = step_speed(args.device)
    if "changes" in parts:
        results["changes"] = change_ratios()
    if "block" in parts:
        results["block_cpu"] = block_ratio()
    if "sparse-adam" in parts:
        from roofline import sparse_adam
        results["sparse_adam"] = sparse_adam()
    if "half-batch" in parts:
        results["half_batch"] = half_batch_step()
    if "threads" in parts:
        results["thread_profile"] = thread_profile()
    if "fixed" in parts:
        results[f"fixed_{args.device}"] = fixed_cost(args.device)
    if "length" in parts:
        results["length"] = length_cost(data, work)
    if "sizes" in parts:
        results["sizes"] = size_cost()
    if "roofline" in parts:
        sys.path.insert(0, str(REPO / "benchmarks"))
        from roofline import roofline
        results["roofline"] = roofline()
    if "loop-mlp" in parts:
        sys.path.insert(0, str(REPO / "benchmarks"))
        from roofline import loop_mlp
        results["loop_mlp"] = {str(n): loop_mlp(n) for n in (16384, 32768)}
    if "touched" in parts:
        sys.path.insert(0, str(REPO / "benchmarks"))
        from roofline import touched
        if not (work / "explore" / "fit" / "checkpoint.pt").exists():
            explore_time(data, work, rounds=0)
        results["touched"] = touched(work / "explore")
    if "clip" in parts:
        results["clip"] = clip_time(data, work)
    if "explore" in parts:
        results["explore"] = explore_time(data, work)
    if "prefetch" in parts:
        results["prefetch"] = prefetch_speed(data, work)
    if "curve" in parts:
        results["curve"] = aj_curve(data, work)
    elif "plot" in parts and "curve" in results:   # redraw from the JSON
        plot_curve(results["curve"], REPO / "docs" / "fit_speed_aj_vs_time.png")
    if "dense" in parts:
        results["dense"] = dense_speed(work)
    if "scene" in parts:
        results["long_scene"] = long_scene(data, work)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(results, indent=1))
    print(f"wrote {out_path}")


if __name__ == "__main__":
    main()
