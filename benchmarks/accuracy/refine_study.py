"""What the flow-anchored refinement (``ompp.tracking.refine``) does to AJ, from an
``ompp eval`` work folder, with no second fit: each video's ``eval_tracks.npz`` (the fit's
and the chain's tracks) and its prepared scene (its consecutive flows and their checks).

    python benchmarks/accuracy/refine_study.py WORK [--decays 0,0.8,0.95,1] [--radii 8,16,32,inf]

For every decay (``inference.refine_decay``) and radius (``inference.refine_radius_px``,
pixels at 480 rows) it prints the mean AJ, delta_avg and OA over the videos, the number of
videos more than 1 AJ below the chain, and per video the AJ minus the chain's. Decay 0 is
the fit's own positions (``fit_unrefined_tracks`` where the eval refined them).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from data_prep.scene import Scene
from ompp.common.units import REFERENCE_HEIGHT, scaled_threshold
from ompp.evaluation.against_chain import PREFIX, aj_split, chain_comparison, format_comparison
from ompp.evaluation.evaluate import TRACKS_FILE
from ompp.evaluation.metrics import Truth, tapvid_metrics
from ompp.tracking.refine import refine_with_flow


def load(folder: Path):
    """(saved tracks, scene, queries and fitted tracks in working pixels), or None where the
    folder has no saved tracks or they do not cover every frame of the scene."""
    f = folder / TRACKS_FILE
    if not f.exists():
        return None
    z = dict(np.load(f))
    scene_dir = folder / "scene"
    if not scene_dir.exists() and folder.name.startswith("fit-"):
        # benchmarks/accuracy/exact_inputs.py keeps each variant's scene beside its fit
        scene_dir = folder.parent / ("scene-" + folder.name[4:])
    scene = Scene(scene_dir)
    if z["fit_tracks"].shape[1] != scene.n_frames:
        return None
    s = np.array(scene.to_input_scale)
    q = z["queries"].astype(np.float64).copy()
    q[:, 1:] /= s
    # an eval made with the refinement on keeps the fit's own positions beside its output
    fitted = z.get("fit_unrefined_tracks", z["fit_tracks"])
    return z, scene, q, (fitted / s).astype(np.float32), s


def videos_under(works: list[Path], loader) -> dict:
    """{video: loader(folder)} for every folder of the ``works`` that holds an eval's saved
    tracks and that ``loader`` does not turn down (None); printed, and refused when empty."""
    videos = {}
    for work in works:
        for folder in sorted(p for p in work.iterdir()
                             if p.is_dir() and (p / TRACKS_FILE).exists()):
            got = loader(folder)
            if got is not None:
                videos[folder.name] = got
    if not videos:
        raise SystemExit(f"no usable {TRACKS_FILE} under {', '.join(map(str, works))}: run "
                         "ompp eval there first")
    print(f"{len(videos)} videos: {', '.join(videos)}")
    return videos


def scores(z, tracks, occ, mode, in_size):
    w, h = in_size
    return tapvid_metrics(Truth(z["queries"], z["gt"], z["gt_occluded"], w, h), tracks, occ, mode)


def compare(videos, decay: float, radius: float, mode: str) -> str:
    """``format_comparison``'s table of the refined fit against the chain, every video."""
    detail = {}
    for name, (z, scene, q, fit, s) in videos.items():
        px = scaled_threshold(radius, REFERENCE_HEIGHT, scene.size[1])
        ref = refine_with_flow(fit, z["fit_occluded"], q, scene, decay, px) * s
        w, h = scene.input_size
        truth = Truth(z["queries"], z["gt"], z["gt_occluded"], w, h)
        split = {m: aj_split(truth, t, o, mode) for m, t, o in
                 (("fit", ref, z["fit_occluded"]),
                  ("chain", z["chain_tracks"], z["chain_occluded"]))}
        detail[name] = dict(
            chain_comparison(truth, ref, z["chain_tracks"], z["chain_occluded"], mode),
            **{f"{PREFIX}/aj/{m}/{k}": v for m, sp in split.items()
               for k, v in dict(AJ=sp.AJ, **sp.as_dict()).items()})
    return format_comparison(detail)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("work", type=Path, nargs="+")
    ap.add_argument("--decays", default="0,0.8,0.9,0.95,1")
    ap.add_argument("--radii", default="8,16,32,inf")
    ap.add_argument("--mode", default="strided")
    ap.add_argument("--json", type=Path, help="write every row here")
    ap.add_argument("--compare", metavar="DECAY,RADIUS",
                    help="also print the point-by-point table against the chain "
                         "(ompp eval --against-chain's) of the fit refined so")
    a = ap.parse_args(argv)
    decays = [float(v) for v in a.decays.split(",")]
    radii = [float(v) for v in a.radii.split(",")]
    videos = videos_under(a.work, load)
    chain = {n: scores(z, z["chain_tracks"], z["chain_occluded"], a.mode, sc.input_size)
             for n, (z, sc, *_ ) in videos.items()}
    mc = {k: np.mean([r[k] for r in chain.values()]) for k in ("AJ", "delta_avg", "OA")}
    print(f"chain: AJ {mc['AJ']:6.2f}  delta_avg {mc['delta_avg']:6.2f}  OA {mc['OA']:6.2f}  | "
          + " ".join(f"{n[:8]} {r['AJ']:.1f}" for n, r in chain.items()))
    rows = []
    for decay in decays:
        for radius in radii if decay > 0 else radii[:1]:
            per = {}
            for name, (z, scene, q, fit, s) in videos.items():
                px = scaled_threshold(radius, REFERENCE_HEIGHT, scene.size[1])
                ref = refine_with_flow(fit, z["fit_occluded"], q, scene, decay, px)
                per[name] = scores(z, ref * s, z["fit_occluded"], a.mode, scene.input_size)
            mean = {k: float(np.mean([r[k] for r in per.values()]))
                    for k in ("AJ", "delta_avg", "OA")}
            below = sum(per[n]["AJ"] < chain[n]["AJ"] - 1 for n in per)
            print(f"decay {decay:>4g} radius {radius:>4g}: AJ {mean['AJ']:6.2f}  delta_avg "
                  f"{mean['delta_avg']:6.2f}  OA {mean['OA']:6.2f}  below chain-1: {below}  | "
                  + " ".join(f"{n[:8]} {per[n]['AJ'] - chain[n]['AJ']:+.1f}" for n in per),
                  flush=True)
            rows.append(dict(decay=decay, radius=radius, mean=mean, below_chain=below,
                             per_video={n: {k: float(r[k]) for k in ("AJ", "delta_avg", "OA")}
                                        for n, r in per.items()}))
    if a.compare:
        decay, radius = (float(v) for v in a.compare.split(","))
        print(f"\nrefined at decay {decay:g}, radius {radius:g} px, against chained flow")
        print(compare(videos, decay, radius, a.mode))
    if a.json:
        a.json.write_text(json.dumps(dict(chain={n: {k: float(r[k]) for k in
                                                     ("AJ", "delta_avg", "OA")}
                                                 for n, r in chain.items()},
                                          rows=rows), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
