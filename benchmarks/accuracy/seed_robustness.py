"""Seed robustness as the paper's Table 4: the same clips fitted with several seeds, with and
without the depth prior; prints min, max, mean and std of delta_avg and AJ per clip.

    python benchmarks/accuracy/seed_robustness.py [--clips breakdance,dogs-jump,parkour]
        [--seeds 5] [--iterations N] [--jobs 2] [--work DIR] [--out FILE]

"without the depth prior" is the ``no-depth`` ablation (constant depth, maps frozen, depth
losses off). Variants that share preparation share one prepared scene per clip, so the
seeds cost only their fits. One worker process per core, one thread each.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ompp.config import preset, with_ablation, with_iterations, with_seed
from ompp.evaluation.datasets import data_root
from ompp.evaluation.evaluate import evaluate_variants, summarise
from ompp.evaluation.options import EvalOptions


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clips", default="breakdance,dogs-jump,parkour")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--work", default="ompp-seed-work")
    ap.add_argument("--out", default=None)
    ap.add_argument("--variants", default="prior,no-prior",
                    help="which of prior (the preset's depth prior) and no-prior to fit")
    args = ap.parse_args()
    base = preset("cpu")
    if args.iterations:
        base = with_iterations(base, args.iterations)
    variants = {}
    chosen = args.variants.split(",")
    for prior, cfg in (("prior", base), ("no-prior", with_ablation(base, "no-depth"))):
        if prior not in chosen:
            continue
        for s in range(args.seeds):
            variants[f"{prior}/seed{s}"] = with_seed(cfg, 1000 + s)
    folders = [data_root() / "tapvid_davis_32f" / c for c in args.clips.split(",")]
    res = evaluate_variants(folders, variants, args.work, "strided",
                            EvalOptions(workers=args.jobs, baseline=False))
    table = {}
    print(f"{'clip':<14}{'prior':<10}{'metric':<10}{'min':>8}{'max':>8}{'mean':>8}{'std':>8}")
    for clip, rows in res.items():
        for prior in chosen:
            for metric in ("delta_avg", "AJ"):
                vals = [rows[k].get(metric) for k in rows if k.startswith(prior + "/")]
                s = table.setdefault(clip, {}).setdefault(prior, {})[metric] = summarise(vals)
                print(f"{clip:<14}{prior:<10}{metric:<10}" +
                      "".join(f"{s[k]:8.2f}" for k in ("min", "max", "mean", "std")))
    if args.out:
        Path(args.out).write_text(json.dumps(dict(iterations=args.iterations or
                                                  base.train.iterations, seeds=args.seeds,
                                                  table=table, runs=res), indent=1,
                                             default=float))


if __name__ == "__main__":
    main()
