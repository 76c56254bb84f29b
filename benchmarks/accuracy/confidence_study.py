"""What the confidence (``ompp.tracking.confidence``) does to AJ, from an ``ompp eval`` work
folder, with no second fit: each video's ``eval_tracks.npz`` (the fit's and the chain's
tracks) and its prepared scene (its consecutive flows and their checks).

    python benchmarks/accuracy/confidence_study.py WORK [--scales 4,8,16] [--mins 0,0.3,0.5,0.7]

For every scale (``inference.confidence_px``) and threshold (``inference.min_confidence``)
it prints the mean AJ, delta_avg and OA over the videos, and per video the AJ; a threshold
of 0 is the fit as it was scored. It also reports how well the confidence ranks the fit's
errors where the truth is visible: the share of points within 4 px (256 x 256) among
the confident and the unconfident ones.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from data_prep.scene import Scene
from ompp.common.units import REFERENCE_HEIGHT, scaled_threshold
from ompp.evaluation.evaluate import TRACKS_FILE
from ompp.evaluation.metrics import Truth, tapvid_metrics, to_tapvid_raster
from ompp.tracking.confidence import confidence, flow_disagreements

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))   # the repository: benchmarks.*

from benchmarks.accuracy.refine_study import videos_under  # noqa: E402


def video_errors(folder: Path):
    """The saved tracks of one video and the fit's (chain, step) disagreements in working
    pixels; None where the folder has no saved tracks."""
    f = folder / TRACKS_FILE
    if not f.exists():
        return None
    z = dict(np.load(f))
    scene = Scene(folder / "scene")
    sx, sy = scene.to_input_scale
    s = np.array([sx, sy])
    q = z["queries"].astype(np.float64).copy()
    q[:, 1:] /= s
    n = scene.n_frames
    tracks = z["fit_tracks"] / s
    if tracks.shape[1] < n:   # scored on the annotated frames only
        n = tracks.shape[1]
    chain_err, step_err = flow_disagreements(tracks.astype(np.float32), q, scene.flow,
                                             scene.mask)
    return z, chain_err[:, :n], step_err[:, :n], scene.size, scene.input_size


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("work", type=Path)
    ap.add_argument("--scales", default="4,8,16")
    ap.add_argument("--mins", default="0,0.3,0.5,0.7")
    ap.add_argument("--mode", default="strided")
    a = ap.parse_args(argv)
    scales = [float(v) for v in a.scales.split(",")]
    mins = [float(v) for v in a.mins.split(",")]
    videos = videos_under([a.work], video_errors)
    for scale in scales:
        for m in mins:
            rows = {}
            ranks = []
            for name, (z, ce, se, size, in_size) in videos.items():
                px = scaled_threshold(scale, REFERENCE_HEIGHT, size[1])
                conf = confidence(ce, se, px)
                occ = z["fit_occluded"] | (conf < m)
                qt = np.round(z["queries"][:, 0]).astype(int)
                occ[np.arange(len(qt)), qt] = False
                w, h = in_size
                mt = tapvid_metrics(Truth(z["queries"], z["gt"], z["gt_occluded"], w, h),
                                    z["fit_tracks"], occ, a.mode)
                rows[name] = mt
                vis = ~z["gt_occluded"]
                vis[np.arange(len(qt)), qt] = False
                err = np.linalg.norm(to_tapvid_raster(z["fit_tracks"], w, h)
                                     - to_tapvid_raster(z["gt"], w, h), axis=-1)
                good = conf >= 0.5
                ranks.append(((err < 4) & vis & good).sum() / max((vis & good).sum(), 1))
                ranks.append(((err < 4) & vis & ~good).sum() / max((vis & ~good).sum(), 1))
            mean = {k: np.mean([r[k] for r in rows.values()]) for k in ("AJ", "delta_avg", "OA")}
            per = " ".join(f"{n[:8]} {r['AJ']:.1f}" for n, r in rows.items())
            print(f"scale {scale:>5g} px  min {m:>4g}:  AJ {mean['AJ']:6.2f}  delta_avg "
                  f"{mean['delta_avg']:6.2f}  OA {mean['OA']:6.2f}   within 4 px: confident "
                  f"{100 * np.mean(ranks[0::2]):5.1f}%, not {100 * np.mean(ranks[1::2]):5.1f}%"
                  f"  | {per}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
