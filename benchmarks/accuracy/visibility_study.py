"""Where the AJ lost to visibility goes, from an ``ompp eval --against-chain`` work folder
with no second fit: oracles that bound what a better visibility could buy, the simplest
rule that uses the chain's checks, and an appearance test, each scored on the fit's own
(refined) positions.

    python benchmarks/accuracy/visibility_study.py WORK [--mode strided] [--ncc 0.2,0.4,0.6]

Rows (mean over the videos, then per video AJ):

- ``fit``: as scored.
- ``oracle: true visibility``: the fit's positions with the annotated visibility.
- ``oracle: hide > K px``: true visibility, and every point more than K px (256 x 256)
  from the truth called occluded: the most a visibility test can buy for these positions.
- ``fit or chain lost``: occluded where the fit says so or where the chain's own
  forward-backward check has failed (the chained flow's visibility).
- ``confidence < 0.5``: occluded where the fit says so or where its confidence
  (``ompp.tracking.confidence``, saved by the eval) is below 0.5.
- ``appearance < c``: occluded where the fit says so or where the normalised
  cross-correlation of the colour patch at the fitted position against the query's patch
  is below c; ``, conf. < 0.5``: only where the confidence is below 0.5 as well.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from data_prep.flow import warp_sample
from ompp.common.units import REFERENCE_HEIGHT, scaled_threshold
from ompp.evaluation.metrics import Truth, tapvid_metrics, to_tapvid_raster

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))   # the repository: benchmarks.*

from benchmarks.accuracy.refine_study import load as refine_study_load, videos_under  # noqa: E402

PATCH_RADIUS_PX = 8.0
"""Half the side of the appearance patch, pixels at ``REFERENCE_HEIGHT`` rows."""


def patch_ncc(frames: np.ndarray, tracks: np.ndarray, queries: np.ndarray,
              radius: int) -> np.ndarray:
    """(Q, T) normalised cross-correlation in [-1, 1] of the grey patch around each fitted
    position (tracks (Q, T, 2), (x, y) working pixels) against the patch around its query
    ((Q, 3) t, x, y) in (T, H, W, 3) frames; patches of (2 radius + 1)^2 bilinear samples."""
    q_n, n = tracks.shape[:2]
    d = np.arange(-radius, radius + 1, dtype=np.float32)
    off = np.stack(np.meshgrid(d, d), axis=-1).reshape(-1, 2)          # (K, 2)
    img = frames.astype(np.float32)
    c = img.shape[-1]
    patches = np.zeros((q_n, n, len(off) * c), np.float32)
    for t in range(n):
        pts = tracks[:, t, None, :] + off[None]                          # (Q, K, 2)
        patches[:, t] = warp_sample(img[t], pts).reshape(q_n, -1)
    qt = np.round(queries[:, 0]).astype(np.int64)
    ref = np.zeros((q_n, len(off) * c), np.float32)
    for t in np.unique(qt):
        rows = qt == t
        ref[rows] = warp_sample(img[t], queries[rows, None, 1:].astype(np.float32)
                                + off[None]).reshape(rows.sum(), -1)

    def normed(p):
        p = p - p.mean(axis=-1, keepdims=True)
        return p / (np.linalg.norm(p, axis=-1, keepdims=True) + 1e-3)

    return np.einsum("qtk,qk->qt", normed(patches), normed(ref))


def load(folder: Path):
    """(saved tracks, (Q, T) appearance NCC of the scored positions, input size), or None
    where ``refine_study.load`` turns the folder down."""
    got = refine_study_load(folder)
    if got is None:
        return None
    z, scene, q, _, s = got
    tracks = (z["fit_tracks"] / s).astype(np.float32)   # the scored (refined) positions
    radius = max(1, round(scaled_threshold(PATCH_RADIUS_PX, REFERENCE_HEIGHT, scene.size[1])))
    ncc = patch_ncc(np.asarray(scene.frames()), tracks, q, radius)
    return z, ncc, scene.input_size


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("work", type=Path, nargs="+")
    ap.add_argument("--mode", default="strided")
    ap.add_argument("--hide", default="4,8,16")
    ap.add_argument("--ncc", default="0.2,0.4,0.6")
    a = ap.parse_args(argv)
    videos = videos_under(a.work, load)
    rules = {"fit": lambda z, ncc, err: z["fit_occluded"],
             "chain (its own positions)": None,
             "oracle: true visibility": lambda z, ncc, err: z["gt_occluded"]}
    for k in (float(v) for v in a.hide.split(",")):
        rules[f"oracle: hide > {k:g} px"] = (lambda k: lambda z, ncc, err:
                                             z["gt_occluded"] | (err > k))(k)
    rules["fit or chain lost"] = lambda z, ncc, err: z["fit_occluded"] | z["chain_occluded"]
    rules["confidence < 0.5"] = lambda z, ncc, err: z["fit_occluded"] | (z["fit_confidence"]
                                                                         < 0.5)
    for c in (float(v) for v in a.ncc.split(",")):
        rules[f"appearance < {c:g}"] = (lambda c: lambda z, ncc, err:
                                        z["fit_occluded"] | (ncc < c))(c)
        rules[f"appearance < {c:g}, conf. < 0.5"] = (
            lambda c: lambda z, ncc, err: z["fit_occluded"] | ((ncc < c)
                                                               & (z["fit_confidence"] < 0.5)))(c)
    for label, rule in rules.items():
        per = {}
        for name, (z, ncc, (w, h)) in videos.items():
            qt = np.round(z["queries"][:, 0]).astype(int)
            err = np.linalg.norm(to_tapvid_raster(z["fit_tracks"], w, h)
                                 - to_tapvid_raster(z["gt"], w, h), axis=-1)
            if rule is None:
                tracks, occ = z["chain_tracks"], z["chain_occluded"].copy()
            else:
                tracks, occ = z["fit_tracks"], rule(z, ncc, err).copy()
            occ[np.arange(len(qt)), qt] = False
            per[name] = tapvid_metrics(Truth(z["queries"], z["gt"], z["gt_occluded"], w, h),
                                       tracks, occ, a.mode)
        mean = {k: np.mean([r[k] for r in per.values()]) for k in ("AJ", "delta_avg", "OA")}
        line = " ".join(f"{n[:8]} {r['AJ']:.1f}" for n, r in per.items())
        print(f"{label:<28} AJ {mean['AJ']:6.2f}  delta_avg {mean['delta_avg']:6.2f}  OA "
              f"{mean['OA']:6.2f}  | {line}")
    # how well the appearance separates right from wrong positions where the truth is visible
    rights, wrongs = [], []
    for name, (z, ncc, (w, h)) in videos.items():
        qt = np.round(z["queries"][:, 0]).astype(int)
        vis = ~z["gt_occluded"]
        vis[np.arange(len(qt)), qt] = False
        err = np.linalg.norm(to_tapvid_raster(z["fit_tracks"], w, h)
                             - to_tapvid_raster(z["gt"], w, h), axis=-1)
        rights.append(ncc[vis & (err < 4)])
        wrongs.append(ncc[vis & (err > 16)])
    r, wr = np.concatenate(rights), np.concatenate(wrongs)
    for c in (float(v) for v in a.ncc.split(",")):
        print(f"appearance < {c:g}: hides {100 * np.mean(r < c):5.1f}% of positions within "
              f"4 px and {100 * np.mean(wr < c):5.1f}% of those more than 16 px off "
              f"({len(r)} and {len(wr)} visible points)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
