"""A roofline of the training step: what each part of it must compute and move, what this
machine's one core can do, and how close the step comes.

    python benchmarks/roofline.py [--batch 16384] [--out FILE]

(also ``python benchmarks/fit_speed.py --parts roofline``, which adds the result to the
fit-speed JSON.)

Three things are measured, all in this one process on one thread:

1. **The machine's limits**:
   - the matrix-multiply rate at the step's own shapes (the coupling blocks' MLP layers
     over the batch, the grid-node projection of ``CadexCoupling.fused_table``) and at a
     large square product (the core's peak);
   - the streaming memory bandwidth (a copy and a sum of 256 MiB; the faster binds);
   - the rate of gathering rows at random from a table the size of one block's projected
     grid table (the lookups of ``grid_rows``).
2. **The work of each part of the step**, counted from the model's shapes:
   - floating-point operations and bytes moved per correspondence: grid-row gathers and
     their scatter, the MLP layers, the piecewise-linear map, the depth lookups;
   - per step: the table projection and Adam over every parameter.
   Each correspondence passes every block twice, ``T_i`` and ``T_j^-1``.
3. **The time of each part**, from a profile of the fast path's step at the batch, by
   operation (self time); mm/addmm calls are split by shape into MLP and table.

For each part, its bound is ``max(FLOPs / compute limit, bytes / memory limit)``, with the
limit that applies to it. Its fraction is that bound over the measured time; 1 would be
the machine's limit. The step's fraction is the sum of the bounds over the step's wall time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

F32 = 4
"""Bytes of a float32."""
L1_BYTES = 48 * 1024
"""A table up to this size is taken to stay in the L1 data cache during a pass."""


def _rate(fn, work: float, min_seconds: float = 0.3) -> float:
    """work per second of fn() (best of repeated timings over about ``min_seconds``)."""
    fn()
    best, spent = float("inf"), 0.0
    while spent < min_seconds:
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        best, spent = min(best, dt), spent + dt
    return work / best


def mm_rate(m: int, k: int, n: int) -> float:
    """FLOP/s of an (m, k) x (k, n) float32 product."""
    a, b = torch.randn(m, k), torch.randn(k, n)
    return _rate(lambda: torch.mm(a, b), 2.0 * m * k * n)


def machine_limits(shapes: dict[str, tuple[int, int, int]]) -> dict:
    """The core's limits: mm FLOP/s at each named shape and at 1024^3, stream copy and
    random row-gather bandwidth in bytes/s."""
    out = {f"mm {name} {m}x{k}x{n}": mm_rate(m, k, n) for name, (m, k, n) in shapes.items()}
    out["mm peak 1024x1024x1024"] = mm_rate(1024, 1024, 1024)
    src = torch.empty(64 * 2**20)            # 256 MiB
    src.fill_(1.0)
    dst = torch.empty_like(src)
    out["stream copy"] = _rate(lambda: dst.copy_(src), 2.0 * src.numel() * F32)
    out["stream read"] = _rate(lambda: src.sum(), src.numel() * F32)
    table = torch.randn(96 * 96, 56)          # one block's projected finest grid
    idx = torch.randint(0, len(table), (4 * 16384,))
    out["row gather"] = _rate(lambda: table.index_select(0, idx), idx.numel() * 56 * F32)
    return out


def work_counts(model, cfg) -> dict:
    """{part: (FLOPs, bytes, per)}: per ``"corr"`` (one correspondence) or ``"step"``."""
    blocks = model.deform.blocks
    n_blocks = len(blocks)
    passes = 2 * n_blocks                    # T_i forward and T_j inverse, each block once
    blk = blocks[0]
    h1 = blk.net[0].out_features
    levels = [g.shape for g in blk.spatial.grids]          # (C, S, S)
    rows = 4 * len(levels) + 1 + 2           # corners per level, the frame row, 2 linear
    # only levels too big for the L1 cache move bytes from further out: the coarse grid,
    # the frame rows and the two linear rows stay in L1 over a batch
    far = 4 * sum(1 for _, s, _ in levels if s * s * h1 * F32 > L1_BYTES)
    layers = [m for m in list(blk.net)[2:] if isinstance(m, torch.nn.Linear)]
    mlp_flops = sum(2 * m.in_features * m.out_features for m in layers)
    mlp_bytes = sum((m.in_features + m.out_features) * F32 for m in layers)
    n_out = layers[-1].out_features
    out = {
        "grid rows forward": (passes * 2 * rows * h1, passes * (far + 1) * h1 * F32, "corr"),
        # the scatter into the gradient table (read and write) and the dots of the corners
        "grid rows backward": (passes * 4 * rows * h1, passes * (3 * far + 2) * h1 * F32,
                               "corr"),
        "MLP forward+backward": (passes * 3 * mlp_flops, passes * 3 * mlp_bytes, "corr"),
        # sigmoid (about 4 operations each, the exponential counted as one), knots, the map;
        # backward about twice that
        "piecewise map": (passes * 3 * (6 * n_out + 20), passes * 3 * (n_out + 3) * F32,
                          "corr"),
        # two bilinear depth reads forward (source, target) and their scatter backward
        "depth sampling": (2 * 3 * 16, 2 * 3 * 4 * F32, "corr"),
    }
    table_flops = sum(2 * s * s * c * h1 for c, s, _ in levels) * n_blocks
    table_bytes = sum(s * s * (c + h1) * F32 for c, s, _ in levels) * n_blocks
    out["table projection"] = (3 * table_flops, 3 * table_bytes, "step")
    n_params = sum(p.numel() for p in model.parameters() if p.requires_grad)
    # fused Adam reads parameter, gradient and both moments and writes three of them
    out["Adam"] = (12 * n_params, 7 * n_params * F32, "step")
    return out | {"_params": n_params}


GROUPS = {
    "grid rows forward": ("_GridRows",),
    "grid rows backward": ("_GridRowsBackward",),
    "piecewise map": ("_PiecewiseLinear", "_PiecewiseLinearBackward"),
    "depth sampling": ("_SampleMaps", "_SampleMapsBackward"),
    "Adam": ("aten::_fused_adam_", "Optimizer.step#Adam.step"),
}


def profile_parts(step, n: int, n_points: int, steps: int = 4) -> tuple[dict, float]:
    """{part: ms per step} of the fast step at batch n by self time, mm/addmm split by
    shape (a first dimension of ``n_points``, the points through the blocks, is the MLP),
    and the step's wall ms (outside the profiler, same steps)."""
    from torch.profiler import profile
    for k in range(2):
        step(n, k)
    wall = sum(step(n, k) for k in range(steps)) / steps
    with profile(record_shapes=True) as prof:
        for k in range(steps):
            step(n, k)
    parts: dict[str, float] = {}
    for e in prof.key_averages(group_by_input_shape=True):
        ms = e.self_cpu_time_total / (1e3 * steps)
        name = e.key
        if name in ("aten::mm", "aten::addmm"):
            dims = [s for s in e.input_shapes if s]
            mlp = any(n_points in s or n in s for s in dims if len(s) == 2)
            part = "MLP forward+backward" if mlp else "table projection"
        else:
            part = next((g for g, keys in GROUPS.items() if name in keys), "other")
        parts[part] = parts.get(part, 0.0) + ms
    return parts, 1e3 * wall


def roofline(batch: int = 16384) -> dict:
    from fit_speed import _step_timer
    from ompp.config import preset
    torch.set_num_threads(1)
    cfg = preset("cpu")
    step = _step_timer(cfg, "cpu")
    from ompp.model.tracker import TrackerModel
    prior = torch.ones(32, 480, 854)
    model = TrackerModel(prior, cfg, seed=cfg.train.seed)
    work = work_counts(model, cfg)
    n_params = work.pop("_params")
    blk = model.deform.blocks[0]
    h1 = blk.net[0].out_features
    lin = [m for m in list(blk.net)[2:] if isinstance(m, torch.nn.Linear)]
    p = 2 * batch                              # points through each block: both halves
    c, s = blk.spatial.grids[-1].shape[:2]
    shapes = {"MLP": (p, lin[0].in_features, lin[0].out_features),
              "table": (s * s, c, h1)}
    limits = machine_limits(shapes)
    mm_mlp = limits[f"mm MLP {p}x{lin[0].in_features}x{lin[0].out_features}"]
    mm_table = limits[f"mm table {s * s}x{c}x{h1}"]
    # the memory limit is the faster of the two streams (a copy also pays its write-allocate)
    stream = max(limits["stream copy"], limits["stream read"])
    gather = limits["row gather"]
    # which limits bind each part: (compute FLOP/s, memory bytes/s)
    bind = {"grid rows forward": (mm_mlp, gather), "grid rows backward": (mm_mlp, gather),
            "MLP forward+backward": (mm_mlp, stream), "piecewise map": (mm_mlp, stream),
            "depth sampling": (mm_mlp, gather), "table projection": (mm_table, stream),
            "Adam": (mm_mlp, stream)}
    measured, wall_ms = profile_parts(step, batch, p)
    rows, bound_total = [], 0.0
    for part, (flops, nbytes, per) in work.items():
        k = batch if per == "corr" else 1
        f, b = flops * k, nbytes * k
        comp, mem = bind[part]
        bound_ms = 1e3 * max(f / comp, b / mem)
        which = "compute" if f / comp >= b / mem else "memory"
        ms = measured.get(part, 0.0)
        bound_total += bound_ms
        rows.append(dict(part=part, flops_per=flops, bytes_per=nbytes, per=per,
                         ms=ms, bound_ms=bound_ms, binding=which,
                         fraction=bound_ms / ms if ms else None,
                         gflops=f / (ms * 1e6) if ms else None,
                         gbytes=b / (ms * 1e6) if ms else None))
    other = measured.get("other", 0.0)
    print("[roofline] machine, one thread: " + ", ".join(
        f"{k} {v / 1e9:.1f} G{'FLOP' if k.startswith('mm') else 'B'}/s"
        for k, v in limits.items()))
    print(f"[roofline] batch {batch}, {n_params / 1e6:.2f}M parameters; step {wall_ms:.1f} ms "
          f"(profiled parts {sum(measured.values()):.1f} ms, of which other {other:.1f})")
    print(f"[roofline] {'part':24s} {'FLOP/':>9s} {'bytes/':>9s} {'per':>4s} {'ms':>7s} "
          f"{'bound ms':>8s} {'binds':>7s} {'fraction':>8s} {'GFLOP/s':>7s} {'GB/s':>6s}")
    for r in rows:
        frac = f"{r['fraction']:.2f}" if r["fraction"] else "-"
        gf = f"{r['gflops']:.2f}" if r["gflops"] is not None else "-"
        gb = f"{r['gbytes']:.2f}" if r["gbytes"] is not None else "-"
        print(f"[roofline] {r['part']:24s} {r['flops_per']:9.3g} {r['bytes_per']:9.3g} "
              f"{r['per']:>4s} {r['ms']:7.2f} {r['bound_ms']:8.2f} {r['binding']:>7s} "
              f"{frac:>8s} {gf:>7s} {gb:>6s}")
    print(f"[roofline] the step: bound {bound_total:.1f} ms of {wall_ms:.1f} ms wall: fraction "
          f"{bound_total / wall_ms:.3f}, x{wall_ms / bound_total:.1f} from the binding limits")
    return dict(batch=batch, params=n_params, limits=limits, step_ms=wall_ms,
                other_ms=other, bound_ms=bound_total, parts=rows,
                fraction=bound_total / wall_ms)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=16384)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    res = roofline(a.batch)
    if a.out:
        a.out.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
