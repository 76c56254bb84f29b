"""Where the flow residual is: the fit's one-step disagreement with its own consecutive
flows at the tracked points (the queries, on the annotated objects), against its mean
residual over the batches it was fitted to, from an ``ompp eval`` work folder (no second
fit).

    python benchmarks/accuracy/query_residuals.py WORK [WORK ...] [--videos a,b]

For every video: the fitted track's one-step miss (``ompp.tracking.confidence``'s step
disagreement: the previous frame's fitted position moved by that pair's flow, against the
fitted position) in working pixels, where the flow passes its check and the truth says
the point is visible in both frames, as median / mean / share above 4 px; beside it the
batch's flow residual over the fit's last 100 steps. A fit whose batches are fitted but
whose tracked points are not has spent its capacity elsewhere (a minority motion).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))   # the repository: benchmarks.*

from benchmarks.accuracy.fit_residuals import residual_curve  # noqa: E402
from benchmarks.accuracy.refine_study import load  # noqa: E402

from ompp.tracking.confidence import flow_disagreements  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("work", type=Path, nargs="+")
    ap.add_argument("--videos", default=None)
    a = ap.parse_args(argv)
    wanted = set(a.videos.split(",")) if a.videos else None
    print(f"{'work':<24}{'video':<16}{'batch px':>9}{'query med':>10}{'mean':>7}{'>4 px':>7}"
          f"{'pairs':>7}")
    for work in a.work:
        for folder in sorted(p for p in work.iterdir() if p.is_dir()):
            if wanted and folder.name not in wanted:
                continue
            got = load(folder)
            if got is None:
                continue
            z, scene, q, fit, _ = got
            _, step = flow_disagreements(fit, q, scene.flow, scene.mask)
            vis = ~z["gt_occluded"]
            both = np.zeros_like(vis)
            qt = np.round(q[:, 0]).astype(int)
            for i in range(len(q)):
                t = np.arange(vis.shape[1])
                prev = np.clip(t - np.sign(t - qt[i]), 0, vis.shape[1] - 1)
                both[i] = vis[i] & vis[i, prev] & (t != qt[i])
            e = step[both & (step > 0)]
            batch = residual_curve(folder / "fit" / "checkpoint.pt")[-100:].mean()
            print(f"{str(work)[-23:]:<24}{folder.name:<16}{batch:>9.2f}{np.median(e):>10.2f}"
                  f"{e.mean():>7.2f}{100 * (e > 4).mean():>6.1f}%{len(e):>7}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
