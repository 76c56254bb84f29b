"""How wrong the fit's long-term matches are at the annotated points (issue 40).

The fit also learns from the scene's long-term matches (SIFT in the weight-free presets,
frame pairs ``prep.matches.min_gap`` or more apart). For every match pair (i, j) and every
ground-truth point visible in both frames, the matches whose source lies within
``--radius`` px of the point are compared with the annotated motion (the match's motion
applied at the point, as ``pool_error_on_truth.py`` reads pool rows). Errors in pixels at
480 rows; a match more than ``BAD_PX`` off is wrong.

    python benchmarks/accuracy/match_error_on_truth.py EVAL_WORK [--videos a,b] [--radius 8]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from data_prep.patch_check import point_patch_ncc
from data_prep.scene import Scene
from ompp.common.units import REFERENCE_HEIGHT
from ompp.evaluation.datasets import data_root, load_annotated

NCC_RADIUS = 6.0
"""Half the side of the appearance patch, pixels at ``REFERENCE_HEIGHT`` rows (as
``prep.matches.patch_radius_px``)."""

BAD_PX = 8.0
"""A match more than this far (at 480 rows) from the annotated motion is wrong."""


def match_errors(scene: Scene, points: np.ndarray, occluded: np.ndarray, radius: float,
                 min_ncc: float = -1.0) -> dict[str, float]:
    """Points with a match nearby, their share, the median error and the wrong share, over
    the scene's match pairs, for (N, T, 2) working-pixel points and (N, T) occlusion, of
    the matches whose colour patches correlate at least ``min_ncc``
    (``point_patch_ncc``), and the share of all matches that passes."""
    to480 = REFERENCE_HEIGHT / scene.size[1]
    patch = max(1, int(round(NCC_RADIUS / to480)))
    frames = scene.frames()
    m = scene.matches()
    errs, seen, kept = [], 0, 0
    for k, (i, j) in enumerate(m.pairs):
        xy = m.of_pair(k)
        if min_ncc > -1:
            ncc = point_patch_ncc(np.asarray(frames[i]), np.asarray(frames[j]), xy[:, :2],
                                  xy[:, 2:], patch)
            xy = xy[ncc >= min_ncc]
        kept += len(xy)
        both = ~occluded[:, i] & ~occluded[:, j]
        for p_i, p_j in zip(points[both, i], points[both, j]):
            seen += 1
            near = np.flatnonzero(np.abs(xy[:, :2] - p_i).max(1) <= radius)
            if len(near):
                pred = p_i + xy[near, 2:] - xy[near, :2]
                errs.append(float(np.median(np.linalg.norm(pred - p_j, axis=1))) * to480)
    e = np.asarray(errs)
    return dict(points=float(seen), covered=len(e) / max(seen, 1),
                median_px=float(np.median(e)) if len(e) else float("nan"),
                wrong=float((e > BAD_PX).mean()) if len(e) else float("nan"),
                kept=kept / max(len(m), 1))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("work", type=Path)
    ap.add_argument("--videos", default=None)
    ap.add_argument("--data", type=Path, default=None)
    ap.add_argument("--radius", type=float, default=8.0,
                    help="working pixels between a point and a match's source")
    ap.add_argument("--ncc", default="-1", help="comma-separated patch NCC thresholds")
    a = ap.parse_args(argv)
    data = a.data or data_root() / "tapvid_davis_32f"
    names = a.videos.split(",") if a.videos else sorted(
        p.name for p in a.work.iterdir() if (p / "scene").is_dir())
    print(f"video  min NCC  point-pairs  covered  median px  wrong (> {BAD_PX:g} px at 480 "
          "rows)  matches kept")
    for name in names:
        scene = Scene(a.work / name / "scene")
        ann = load_annotated(data / name)
        sx, sy = scene.to_input_scale
        for t in (float(v) for v in a.ncc.split(",")):
            r = match_errors(scene, ann.points / np.array([sx, sy]), ann.occluded, a.radius, t)
            print(f"{name}  {t:5.2f}  {r['points']:8.0f}  {100 * r['covered']:6.1f}%  "
                  f"{r['median_px']:8.2f}  {100 * r['wrong']:6.1f}%  {100 * r['kept']:5.1f}%")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
