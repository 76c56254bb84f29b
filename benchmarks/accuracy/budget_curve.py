"""The budget curve: accuracy against steps per frame, at several video lengths.

Each video's first L frames (``ompp eval --frames``) are fitted for exactly S steps
(``train.budget_frames`` 0, every step schedule scaled to S), one prepared scene per video
and length shared by its fits, and scored as ``ompp eval`` scores them: AJ on TAP-Vid
clips (with ``--truth``, a long video's first frames against the clip's annotations),
delta_seg on BADJA clips. One row per fit goes to ``--out`` (JSON), written after each
fit; a row already there is not fitted again, so a killed run resumes. ``--plot`` draws
the curve from one or more such files.

    python benchmarks/accuracy/budget_curve.py DATASET --videos parkour,soapbox --lengths 5,16 \\
        --steps 150,300,600 [--per-frame] [--truth DIR] [--scenes DIR] [--preset cpu] \\
        [--set FIELD=VALUE ...] --work DIR --out F.json        # minutes to hours
    python benchmarks/accuracy/budget_curve.py --plot F.json [F2.json ...] \\
        --figure docs/budget_curve.png

``--per-frame``: the ``--steps`` values are steps per frame (S = value x L). ``--scenes``:
a folder of earlier eval work (``SRC/<video>/scene``) whose prepared scenes the
whole-length fits reuse (hard links), so a long video is not prepared again. One torch
thread (``--threads``); run one process per core, each on its own videos.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from pathlib import Path

BENCHMARK_FIELDS = ("AJ", "delta_avg", "OA", "AJ_reid", "delta_seg", "seconds",
                    "fit_seconds", "prep_seconds")
"""What each row keeps of the fit's scores (those the video's kind has)."""


def fit_rows(args) -> None:
    import torch

    from data_prep.video import probe_video
    from ompp.cli.settings import parse_settings
    from ompp.common.options import RunOptions
    from ompp.config import preset, with_fields, with_iterations
    from ompp.evaluation.datasets import list_videos
    from ompp.evaluation.evaluate import evaluate_video
    from ompp.evaluation.options import EvalOptions

    torch.set_num_threads(args.threads)
    base = with_fields(preset(args.preset), parse_settings(args.set))
    base = with_fields(base, {"train.budget_frames": 0})
    out = Path(args.out)
    rows = json.loads(out.read_text())["rows"] if out.exists() else []
    done = {(r["video"], r["frames"], r["steps"]) for r in rows}
    folders = {v.name: v for v in list_videos(args.dataset, args.truth)}
    for name in args.videos.split(","):
        folder = folders[name]
        total = probe_video(folder / "frames")[0]
        for length in (int(x) for x in args.lengths.split(",")):
            n = min(length, total)
            work = Path(args.work) / name / f"frames{n}"
            scene = work / "scene"
            src = Path(args.scenes) / name / "scene" if args.scenes else None
            if n == total and src is not None and src.is_dir() and not scene.exists():
                shutil.copytree(src, scene, copy_function=os.link)   # links, not copies
            for value in (int(x) for x in args.steps.split(",")):
                steps = value * n if args.per_frame else value
                if (name, n, steps) in done:
                    continue
                cfg = with_iterations(base, steps)
                first = not any(r["video"] == name and r["frames"] == n for r in rows)
                t0 = time.perf_counter()
                res = evaluate_video(folder, cfg, args.mode, work / f"fit-{steps}", EvalOptions(
                    truth=args.truth, frames=n if n < total else None, baseline=first,
                    run=RunOptions(scene_dir=scene, log=print if args.verbose else _quiet)))
                fit, chain = res["ompp"], res.get("chained-flow")
                row = dict(video=name, frames=n, steps=steps, steps_per_frame=steps / n,
                           preset=cfg.name, wall_seconds=time.perf_counter() - t0,
                           **_finite(fit, BENCHMARK_FIELDS))
                if chain is not None:
                    row["chain"] = _finite(chain, ("AJ", "delta_avg", "OA", "delta_seg"))
                rows.append(row)
                tmp = out.with_suffix(".tmp")
                tmp.write_text(json.dumps(dict(dataset=str(args.dataset), truth=args.truth,
                                               mode=args.mode, sets=args.set, rows=rows),
                                          indent=1))
                tmp.replace(out)
                score = row.get("AJ", row.get("delta_seg"))
                print(f"[budget] {name} {n} frames, {steps} steps ({steps / n:.0f} per frame): "
                      f"{score:.2f} in {row['wall_seconds']:.0f} s", flush=True)


def _finite(scores, names) -> dict[str, float]:
    """The named scores that have a finite value (strict JSON has no NaN)."""
    import math
    return {k: float(scores.get(k)) for k in names
            if scores.get(k) is not None and math.isfinite(scores.get(k))}


def _quiet(line: str) -> None:
    """A log that drops its lines."""


def plot(files: list[str], figure: str) -> None:
    """AJ (or delta_seg) against steps per frame, a line per video and length, the chain's
    score as a dotted line of the same colour."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker
    rows = [r for f in files for r in json.loads(Path(f).read_text())["rows"]]
    kinds = [k for k in ("AJ", "delta_seg") if any(k in r for r in rows)]
    fig, axes = plt.subplots(1, len(kinds), figsize=(6.4 * len(kinds), 5.6), squeeze=False)
    videos = sorted({r["video"] for r in rows})
    colours = {v: plt.get_cmap("tab10")(i % 10) for i, v in enumerate(videos)}
    markers = "osD^v<>p"
    for ax, kind in zip(axes[0], kinds):
        mine = [r for r in rows if kind in r]
        lengths = sorted({r["frames"] for r in mine})
        for v in sorted({r["video"] for r in mine}):
            for i, n in enumerate(lengths):
                line = sorted((r for r in mine if r["video"] == v and r["frames"] == n),
                              key=lambda r: r["steps"])
                if not line:
                    continue
                xs, ys = [r["steps_per_frame"] for r in line], [r[kind] for r in line]
                ax.plot(xs, ys, marker=markers[i % len(markers)], color=colours[v],
                        label=f"{v}, {n} frames")
                for x, y, r in zip(xs, ys, line):   # the total, which sets the time
                    ax.annotate(f"{r['steps']}", (x, y), textcoords="offset points",
                                xytext=(4, 4), fontsize=6, color=colours[v])
                chain = [r["chain"][kind] for r in line if kind in r.get("chain", {})]
                if chain:
                    ax.axhline(chain[0], color=colours[v], linestyle=":", linewidth=1)
                    ax.annotate(f"chain, {n} frames", (1.0, chain[0]),
                                xycoords=("axes fraction", "data"), xytext=(-2, 2),
                                textcoords="offset points", ha="right", fontsize=6,
                                color=colours[v])
        ax.set_xscale("log")
        ax.xaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xticks(sorted({round(r["steps_per_frame"]) for r in mine}))
        ax.set_xlabel("steps per frame (log scale; each point labelled with its steps)")
        ax.set_ylabel(kind + " on the annotated frames fitted")
        ax.set_title(f"{kind} against the fit's steps; dotted: chained flow")
        # below the axes: inside, it hides the points of the lowest lines
        ax.legend(fontsize=7, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.14))
        ax.grid(alpha=0.3)
    fig.tight_layout()
    Path(figure).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=110)
    print(f"[budget] wrote {figure} ({len(rows)} fits)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset", nargs="?")
    ap.add_argument("--videos")
    ap.add_argument("--lengths", default="32", help="comma-separated frame counts (a count "
                    "past the video's length fits the whole video)")
    ap.add_argument("--steps", default="600,1200,2400")
    ap.add_argument("--per-frame", action="store_true")
    ap.add_argument("--truth", default=None)
    ap.add_argument("--scenes", default=None)
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--mode", default="strided")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--work", default="ompp-budget-work")
    ap.add_argument("--out", default="budget_curve.json")
    ap.add_argument("--verbose", action="store_true", help="print the fits' progress lines")
    ap.add_argument("--plot", nargs="+", default=None, metavar="F.json")
    ap.add_argument("--figure", default="docs/budget_curve.png")
    args = ap.parse_args()
    if args.plot:
        plot(args.plot, args.figure)
    else:
        if not args.dataset or not args.videos:
            ap.error("expected a dataset and --videos (or --plot)")
        fit_rows(args)


if __name__ == "__main__":
    main()
