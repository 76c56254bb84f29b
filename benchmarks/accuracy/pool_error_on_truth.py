"""How wrong the fit's training correspondences are at the annotated points, by frame gap.

The fit learns from the pools of a prepared scene (direct flows up to ``prep.flow.max_gap``
frames apart, chains of consecutive flows filling them and reaching ``prep.chain.max_gap``).
For every pair (i, j) of a clip and every ground-truth point visible in both frames, the
pool rows whose source lies within ``--radius`` px of the point are compared with the
annotated motion (the row's flow plus the point's offset from the row's source, so that a
neighbouring pixel is read as the point itself). A wrong correspondence that reached the
pools teaches the fit the wrong motion however well it is fitted; a point with no row
nearby is not taught there at all. Errors in pixels at 480 rows.

    python benchmarks/accuracy/pool_error_on_truth.py EVAL_WORK [--videos a,b] [--data DIR]

EVAL_WORK is an ``ompp eval`` work folder (its VIDEO/scene folders); DIR the annotated clips
(default: tapvid_davis_32f in the data folder).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from data_prep.scene import Scene
from ompp.common.units import REFERENCE_HEIGHT
from ompp.evaluation.datasets import data_root, load_annotated

BAD_PX = 8.0
"""A correspondence more than this far (at 480 rows) from the annotated motion is wrong."""


def pool_errors(scene: Scene, points: np.ndarray, occluded: np.ndarray, radius: float
                ) -> dict[int, dict[str, float]]:
    """{gap: {"points", "covered", "median_px", "wrong"}} over the scene's pairs, for the
    annotated (N, T, 2) points (working pixels) and (N, T) occlusion."""
    h = scene.size[1]
    to480 = REFERENCE_HEIGHT / h
    by_gap: dict[int, list] = {}
    for i, j in scene.flow_pairs():
        both = ~occluded[:, i] & ~occluded[:, j]
        if not both.any():
            continue
        pool = scene.pool(i, j)
        src, flow = pool.xy(), pool.flow()
        for p_i, p_j in zip(points[both, i], points[both, j]):
            d = np.abs(src - p_i).max(1)
            near = np.flatnonzero(d <= radius)
            entry = by_gap.setdefault(abs(j - i), [])
            if not len(near):
                entry.append(np.nan)
                continue
            pred = p_i + flow[near]        # the row's motion applied at the point
            entry.append(float(np.median(np.linalg.norm(pred - p_j, axis=1))) * to480)
    out = {}
    for gap, errs in sorted(by_gap.items()):
        e = np.asarray(errs)
        cov = np.isfinite(e)
        out[gap] = dict(points=float(len(e)), covered=float(cov.mean()),
                        median_px=float(np.median(e[cov])) if cov.any() else float("nan"),
                        wrong=float((e[cov] > BAD_PX).mean()) if cov.any() else float("nan"))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("work", type=Path)
    ap.add_argument("--videos", default=None)
    ap.add_argument("--data", type=Path, default=None)
    ap.add_argument("--radius", type=float, default=2.0,
                    help="working pixels between a point and a pool row's source")
    a = ap.parse_args(argv)
    data = a.data or data_root() / "tapvid_davis_32f"
    names = a.videos.split(",") if a.videos else sorted(
        p.name for p in a.work.iterdir() if (p / "scene").is_dir())
    for name in names:
        scene = Scene(a.work / name / "scene")
        ann = load_annotated(data / name)
        sx, sy = scene.to_input_scale
        pts = ann.points / np.array([sx, sy])
        res = pool_errors(scene, pts, ann.occluded, a.radius)
        print(f"{name}: gap  points  covered  median px  wrong (> {BAD_PX:g} px at 480 rows)")
        for gap, r in res.items():
            print(f"  {gap:>9}  {r['points']:>6.0f}  {100 * r['covered']:6.1f}%  "
                  f"{r['median_px']:8.2f}  {100 * r['wrong']:6.1f}%")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
