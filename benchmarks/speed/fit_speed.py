"""How fast ompp fits and tracks on this machine: prints the figures and writes them to JSON.

    python benchmarks/speed/fit_speed.py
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
- ``roofline``: ``benchmarks/speed/roofline.py``'s table: each part of the 16k step against the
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
import json
import os
import sys
import time
from pathlib import Path

# short OpenMP spin: torch's idle OpenMP worker would otherwise hold the second core while
# the compiled kernels' second thread wants it (set before torch loads OpenMP)
os.environ.setdefault("GOMP_SPINCOUNT", "30000")

import torch  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from ompp.evaluation.datasets import DATA_ENV, data_root  # noqa: E402

from benchmarks.speed.clip_parts import (  # noqa: E402
    aj_curve, clip_time, dense_speed, explore_time, length_cost, long_scene, plot_curve,
    prefetch_speed)
from benchmarks.speed.step_parts import (  # noqa: E402
    block_ratio, change_ratios, fixed_cost, half_batch_step, size_cost, step_speed,
    thread_profile)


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
        from benchmarks.speed.roofline import sparse_adam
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
        from benchmarks.speed.roofline import roofline
        results["roofline"] = roofline()
    if "loop-mlp" in parts:
        from benchmarks.speed.loop_mlp import loop_mlp
        results["loop_mlp"] = {str(n): loop_mlp(n) for n in (16384, 32768)}
    if "touched" in parts:
        from benchmarks.speed.roofline import touched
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
