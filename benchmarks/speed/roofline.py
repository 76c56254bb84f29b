"""A roofline of the training step: what each part of it must compute and move, what this
machine's one core can do, and how close the step comes.

    python benchmarks/speed/roofline.py [--batch 16384] [--out FILE] [--touched VIDEO_WORK]

(also ``python benchmarks/speed/fit_speed.py --parts roofline``, which adds the result to the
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
   operation (self time); mm/addmm calls are split by shape into MLP and table. Times
   and limits are the best of repeated rounds: on a shared machine the best is the
   nearest to what the code and the core can do.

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

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from benchmarks.speed.timing import best_rate  # noqa: E402

F32 = 4
"""Bytes of a float32."""
L1_BYTES = 48 * 1024
"""A table up to this size is taken to stay in the L1 data cache during a pass."""


def mm_rate(m: int, k: int, n: int) -> float:
    """FLOP/s of an (m, k) x (k, n) float32 product."""
    a, b = torch.randn(m, k), torch.randn(k, n)
    return best_rate(lambda: torch.mm(a, b), 2.0 * m * k * n)


def machine_limits(shapes: dict[str, tuple[int, int, int]]) -> dict:
    """The core's limits: mm FLOP/s at each named shape and at 1024^3, stream copy and
    random row-gather bandwidth in bytes/s."""
    out = {f"mm {name} {m}x{k}x{n}": mm_rate(m, k, n) for name, (m, k, n) in shapes.items()}
    out["mm peak 1024x1024x1024"] = mm_rate(1024, 1024, 1024)
    src = torch.empty(64 * 2**20)            # 256 MiB
    src.fill_(1.0)
    dst = torch.empty_like(src)
    out["stream copy"] = best_rate(lambda: dst.copy_(src), 2.0 * src.numel() * F32)
    out["stream read"] = best_rate(lambda: src.sum(), src.numel() * F32)
    table = torch.randn(96 * 96, 56)          # one block's projected finest grid
    idx = torch.randint(0, len(table), (4 * 16384,))
    out["row gather"] = best_rate(lambda: table.index_select(0, idx), idx.numel() * 56 * F32)
    return out


def work_counts(model) -> dict:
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


def profile_parts(step, n: int, n_points: int, steps: int = 3, rounds: int = 3
                  ) -> tuple[dict, float]:
    """{part: ms per step} of the fast step at batch n by self time, mm/addmm split by
    shape (a dimension of ``n_points``, the points through the blocks, or of n is the MLP),
    and the step's wall ms (outside the profiler). Each is the least of ``rounds`` rounds:
    on a shared machine the least is the nearest to what the code itself costs."""
    from torch.profiler import profile
    for k in range(2):
        step(n, k)
    best: dict[str, float] = {}
    wall = float("inf")
    for _ in range(rounds):
        wall = min(wall, min(step(n, k) for k in range(steps)))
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
        best = {k: min(v, best.get(k, float("inf"))) for k, v in parts.items()}
    return best, 1e3 * wall


def roofline(batch: int = 16384) -> dict:
    from benchmarks.speed.timing import step_timer
    from ompp.config import preset
    torch.set_num_threads(1)
    cfg = preset("cpu")
    step = step_timer(cfg, "cpu")
    model = step.model
    work = work_counts(model)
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


def touched(fit_dir: Path, steps: int = 8) -> dict:
    """What a lazy Adam could skip: for a fitted model (``fit_dir``: an eval's video
    folder, with ``scene`` and ``fit/checkpoint.pt``) and ``steps`` of the ``cpu`` preset's
    batches drawn from its scene, the share of each parameter's elements that get a
    nonzero gradient per step, and the share of Adam's bytes that a lazy update would
    still touch (the other parameters are dense: every element moves)."""
    import numpy as np
    from data_prep.scene import Scene
    from ompp.config import preset
    from ompp.fit.objective import loss_terms
    from ompp.fit.sampler import CorrespondenceSampler
    from ompp.model.tracker import TrackerModel
    cfg = preset("cpu")
    scene = Scene(fit_dir / "scene")
    model = TrackerModel(torch.from_numpy(np.asarray(scene.depth())), cfg, seed=0)
    state = torch.load(fit_dir / "fit" / "checkpoint.pt", weights_only=False)
    model.load_state_dict(state["model"])
    sampler = CorrespondenceSampler(scene, cfg.train, seed=0)
    share: dict[str, list[float]] = {}
    sizes = {n: p.numel() for n, p in model.named_parameters() if p.requires_grad}
    for k in range(steps):
        model.zero_grad(set_to_none=True)
        loss_terms(model, sampler.sample(cfg.train.iterations - 1 - k), cfg.loss,
                   cfg.train.iterations).total.backward()
        for n, p in model.named_parameters():
            if p.grad is not None:
                share.setdefault(n, []).append(float((p.grad != 0).float().mean()))
    mean = {n: float(np.mean(v)) for n, v in share.items()}
    total = sum(sizes.values())
    lazy = sum(sizes[n] * mean.get(n, 0.0) for n in sizes) / total
    big = sorted(sizes, key=lambda n: -sizes[n])[:6]
    for n in big:
        print(f"[touched] {n:40s} {sizes[n] / 1e6:6.3f}M elements, "
              f"{100 * mean.get(n, 0.0):5.1f}% with a gradient per step")
    print(f"[touched] a lazy Adam would still update {100 * lazy:.1f}% of the "
          f"{total / 1e6:.2f}M parameters per step")
    return dict(per_parameter={n: dict(elements=sizes[n], share=mean.get(n, 0.0))
                               for n in sizes}, lazy_share=lazy)


def sparse_adam(batch: int = 16384, rounds: int = 20) -> dict:
    """``_sparse_adam`` over the grids and depth maps, and over the grids alone (a depth
    map's rows are single pixels, the worst case for sparse rows)."""
    return {which: _sparse_adam(batch, rounds, which) for which in ("grids+depth", "grids")}


def _sparse_adam(batch: int, rounds: int, which: str) -> dict:
    """What the ready-made lazy Adam buys: one ``cpu`` step's real gradients at ``batch``
    (``benchmarks.speed.timing.step_timer``), the grid and depth-map parameters laid out node-major
    (rows of channels, as a sparse-row gradient needs), then, best of ``rounds``:

    - the fused dense Adam over them (as ``ompp.fit.optimiser`` runs it);
    - ``torch.optim.SparseAdam`` over the same, each gradient first converted to rows
      (``to_sparse(sparse_dim=1)``, the nonzero rows only), the conversion timed apart.

    ``which``: "grids+depth" or "grids". Returns the parameters' size, the share of rows
    touched and the milliseconds."""
    from benchmarks.speed.timing import step_timer
    from ompp.config import preset
    torch.set_num_threads(1)
    step = step_timer(preset("cpu"), "cpu")
    step(batch, 0)
    params, grads = [], []
    for name, p in step.model.named_parameters():
        if p.grad is None or not ("grids" in name or ("depth" in name and "depth" in which)):
            continue
        rows = p.detach().reshape(p.shape[0], -1).t() if p.dim() == 3 and "grids" in name \
            else p.detach().reshape(-1, 1)
        g = p.grad.reshape(p.shape[0], -1).t() if rows.shape[1] > 1 else p.grad.reshape(-1, 1)
        params.append(rows.contiguous().clone().requires_grad_())
        grads.append(g.contiguous().clone())
    n_el = sum(p.numel() for p in params)
    n_rows = sum(p.shape[0] for p in params)
    touched = sum(int((g != 0).any(1).sum()) for g in grads)

    def best(fn) -> float:
        times = []
        for _ in range(rounds):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return 1e3 * min(times[2:])
    dense = torch.optim.Adam(params, lr=1e-3, fused=True)
    sparse = torch.optim.SparseAdam(params, lr=1e-3)

    def dense_step():
        for p, g in zip(params, grads):
            p.grad = g
        dense.step()

    def convert():
        for p, g in zip(params, grads):
            p.grad = g.to_sparse(sparse_dim=1)

    def sparse_step():
        convert()
        sparse.step()
    out = dict(batch=batch, elements=n_el, rows=n_rows, rows_touched=touched / n_rows,
               dense_ms=best(dense_step), convert_ms=best(convert),
               sparse_ms=best(sparse_step))
    print(f"[sparse-adam] {which}: {n_el / 1e6:.2f}M elements in {n_rows} rows, "
          f"{100 * out['rows_touched']:.1f}% of the rows touched by a {batch} batch; fused "
          f"Adam {out['dense_ms']:.2f} ms, SparseAdam {out['sparse_ms']:.2f} ms (of which the "
          f"conversion to sparse rows {out['convert_ms']:.2f} ms)")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=16384)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--touched", type=Path, default=None, metavar="VIDEO_WORK",
                    help="also measure the share of parameters a batch touches, for the "
                    "fitted model in this eval video folder (scene/ and fit/)")
    a = ap.parse_args(argv)
    res = roofline(a.batch)
    from benchmarks.speed.loop_mlp import loop_mlp
    res["loop_mlp"] = loop_mlp(2 * a.batch)
    if a.touched:
        res["touched"] = touched(a.touched)
    if a.out:
        a.out.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
