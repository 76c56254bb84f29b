"""Is a fit under-trained or stuck: its flow residual along the way, read from the per-step
history every checkpoint of an ``ompp eval`` work folder keeps (no second fit).

    python benchmarks/accuracy/fit_residuals.py WORK [WORK ...] [--videos a,b] [--term pixel_flow]

For every video: the mean flow residual (working pixels, the batch's flow correspondences)
over the 100 steps before each quarter of the fit and at its end, and whether the last
quarter still fell (a fit still learning at its end is under-trained; one that stopped
falling early with a high residual is stuck).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch


def residual_curve(checkpoint: Path, term: str = "pixel_flow") -> np.ndarray:
    """(steps,) residual of every recorded step of a checkpoint's history: ``term`` is a
    ``LossTerms`` name (``pixel_flow``, the batch's flow correspondences;
    ``pixel_supervised``, tracks given as supervision)."""
    state = torch.load(checkpoint, map_location="cpu", weights_only=False)
    return np.asarray([row.get(term, np.nan) for row in state["history"]], np.float64)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("work", type=Path, nargs="+")
    ap.add_argument("--videos", default=None)
    ap.add_argument("--term", default="pixel_flow",
                    help="the residual read: pixel_flow, pixel_longterm or pixel_supervised")
    a = ap.parse_args(argv)
    wanted = set(a.videos.split(",")) if a.videos else None
    print(f"{'work':<28}{'video':<16}{'steps':>6}  residual at 25% / 50% / 75% / end  "
          "(mean of 100 steps)")
    for work in a.work:
        for ck in sorted(work.glob("*/fit/checkpoint.pt")):
            name = ck.parent.parent.name
            if wanted and name not in wanted:
                continue
            r = residual_curve(ck, a.term)
            n = len(r)
            at = [float(r[max(0, int(n * f) - 100):max(1, int(n * f))].mean())
                  for f in (0.25, 0.5, 0.75, 1.0)]
            print(f"{str(work)[-27:]:<28}{name:<16}{n:>6}  " +
                  " / ".join(f"{v:5.2f}" for v in at) +
                  f"   last quarter {100 * (at[3] - at[2]) / at[2]:+.0f}%")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
