"""The training step's parts of ``fit_speed.py``: ``step``, ``fixed``, ``changes``, ``block``,
``half-batch``, ``threads``, ``sizes`` and the step at two lengths (see its docstring)."""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

# short OpenMP spin: torch's idle OpenMP worker would otherwise hold the second core while
# the compiled kernels' second thread wants it (set before torch loads OpenMP)
os.environ.setdefault("GOMP_SPINCOUNT", "30000")

import torch  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from ompp.config import preset, with_fields  # noqa: E402

from benchmarks.speed.timing import medians_in_turn, step_timer  # noqa: E402


def fixed_cost(device: str, sizes=(256, 1024, 4096, 16384), rounds: int = 8) -> dict:
    """Fast-path step seconds at each batch size (median of ``rounds``, the sizes taken in
    turn so that the machine's load falls on all alike), the line through them, and the
    256-point step's profile."""
    import numpy as np
    torch.set_num_threads(1)
    step = step_timer(preset("cpu"), device)
    med = medians_in_turn({n: (lambda k, n=n: step(n, k)) for n in sizes}, rounds)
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
            steps = {on: step_timer(preset("cpu"), "cpu") for on in (False, True)}

            def timed(on, k, n=n, switch=switch, steps=steps):
                switch(on)
                return steps[on](n, k)
            med = medians_in_turn({on: functools.partial(timed, on) for on in (False, True)},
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
                steps = {on: step_timer(with_fields(preset("cpu"), {"deform.block_kernel": on}),
                                         "cpu") for on in (False, True)}
                med = medians_in_turn({on: functools.partial(steps[on], n) for on in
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
    step = step_timer(cpu, "cpu")
    med = medians_in_turn({n: functools.partial(step, n) for n in (full, half)}, rounds)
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
    step = step_timer(preset("cpu"), "cpu")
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
                step = step_timer(with_fields(base, settings[impl]), device)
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
    steps = {k: step_timer(with_fields(preset("cpu"), v), "cpu") for k, v in MODEL_SIZES.items()}
    med = medians_in_turn({k: functools.partial(steps[k], n) for k in steps}, rounds)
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
    steps = {t: step_timer(cfg, "cpu", t) for t in lengths}
    med = medians_in_turn({t: functools.partial(steps[t], n) for t in lengths}, rounds)
    for t in lengths:
        print(f"[length] step of a {t}-frame model, batch {n}: {1e3 * med[t]:.0f} ms "
              f"(x{med[t] / med[lengths[0]]:.2f} the {lengths[0]}-frame step)", flush=True)
    return {str(t): 1e3 * v for t, v in med.items()}
