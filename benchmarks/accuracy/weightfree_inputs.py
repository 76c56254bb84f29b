"""Which weight-free inputs track best: flow estimators scored by the chained-flow tracker,
and long-term matchers scored against the ground-truth tracks, on the TAP-Vid-DAVIS clips.

    python benchmarks/accuracy/weightfree_inputs.py flow    [--videos a,b] \\
        [--methods dis-medium,...]
    python benchmarks/accuracy/weightfree_inputs.py matches [--videos a,b] [--methods sift,orb,...]

flow: each estimator replaces DIS inside the chained-flow baseline (consecutive flows,
forward-backward check), strided queries, official TAP-Vid metrics; a better flow gives a
better chained tracker, and the tracker fits the same flows.
matches: the cpu preset's pairs (frames at least 10 apart); a match is checked where a
ground-truth track visible in both frames starts within 8 px (at 480 rows) of it, and is
correct when its displacement is within 8 px of that track's. Prints precision, matches per
pair and seconds.
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from data_prep.descriptors import dense_sift
from data_prep.flow import dis_flow, to_gray
from data_prep.match_filters import feature_map_matches
from data_prep.matches import long_range_pairs, sift_matches
from data_prep.video import read_video
from ompp.common.units import scaled_threshold
from ompp.config import preset
from ompp.evaluation.baseline import chain_flow
from ompp.evaluation.datasets import data_root, list_videos, load_annotated
from ompp.evaluation.evaluate import score
from ompp.evaluation.metrics import Truth, strided_queries
from ompp.evaluation.scores import HEADLINE


def farneback(a, b):
    return cv2.calcOpticalFlowFarneback(a, b, None, 0.5, 5, 15, 5, 7, 1.5, 0)


FLOWS = {
    "dis-ultrafast": lambda a, b: dis_flow(a, b, "ultrafast"),
    "dis-fast": lambda a, b: dis_flow(a, b, "fast"),
    "dis-medium": lambda a, b: dis_flow(a, b, "medium"),
    "farneback": farneback,
}
if hasattr(cv2, "optflow"):  # opencv-contrib only
    FLOWS["deepflow"] = lambda a, b: cv2.optflow.createOptFlow_DeepFlow().calc(a, b, None)


def bench_flow(videos, methods):
    rows = {m: [] for m in methods}
    for v in videos:
        ann = load_annotated(v)
        frames = read_video(ann.frames_dir)
        q, gt, gt_occ = strided_queries(ann.points, ann.occluded)
        for m in methods:
            t0 = time.perf_counter()
            tracks, occ = chain_flow(frames, q, flow_fn=FLOWS[m])
            r = score(Truth(q, gt, gt_occ, ann.width, ann.height), tracks, occ, "strided").as_dict()
            r["s"] = time.perf_counter() - t0
            rows[m].append(r)
            print(f"{v.name:16s} {m:14s} AJ {r['AJ']:5.1f} d_avg {r['delta_avg']:5.1f} "
                  f"OA {r['OA']:5.1f} TC {r['TC']:.2f} {r['s']:5.1f} s", flush=True)
    print(f"\nmean over {len(videos)} clips")
    print("| flow | AJ | delta_avg | OA | TC | s/clip |\n|---|---|---|---|---|---|")
    for m, rs in rows.items():
        mean = {k: np.mean([r[k] for r in rs]) for k in HEADLINE + ("s",)}
        print(f"| {m} | {mean['AJ']:.2f} | {mean['delta_avg']:.2f} | {mean['OA']:.2f} | "
              f"{mean['TC']:.2f} | {mean['s']:.1f} |")


def match_precision(matches, ann, scale, radius_px):
    """(checked, correct) over all pairs: nearest visible ground-truth track within radius."""
    checked = correct = 0
    pts = ann.points * scale  # (N, T, 2) in working pixels
    vis = ~ann.occluded
    for k, (i, j) in enumerate(matches.pairs):
        xy = matches.of_pair(k)
        both = vis[:, i] & vis[:, j]
        if not both.any() or not len(xy):
            continue
        gi, gj = pts[both, i], pts[both, j]
        d = np.linalg.norm(xy[:, None, :2] - gi[None], axis=-1)
        near = d.argmin(1)
        ok = d[np.arange(len(xy)), near] < radius_px
        err = np.linalg.norm((xy[ok, 2:] - xy[ok, :2]) - (gj[near[ok]] - gi[near[ok]]), axis=1)
        checked += int(ok.sum())
        correct += int((err < radius_px).sum())
    return checked, correct


def bench_matches(videos, methods):
    prep = preset("cpu").prep
    mc, ref = prep.matches, prep.video.reference_height
    rows = {m: [] for m in methods}
    for v in videos:
        ann = load_annotated(v)
        frames = read_video(ann.frames_dir)
        h, w = frames.shape[1:3]
        gray = np.stack([to_gray(f) for f in frames])
        pairs = long_range_pairs(len(frames), mc.min_gap, mc.max_pairs)
        radius = scaled_threshold(8.0, ref, h)
        scale = np.array([w / ann.width, h / ann.height]) if ann.width != w else 1.0
        for m in methods:
            t0 = time.perf_counter()
            if m in ("sift", "orb"):
                spacing = scaled_threshold(mc.min_spacing_px, ref, h)
                mt = sift_matches(gray, pairs, mc.sift_features, mc.ratio, spacing, m)
            elif m == "dense-sift":
                f = mc.dense_filters
                feats = {t: dense_sift(gray[t], prep.features.stride)
                         for t in sorted({t for p in pairs for t in p})}
                mt = feature_map_matches(feats, pairs, (w, h), f,
                                         scaled_threshold(f.density_radius_px, ref, h))
            else:
                raise SystemExit(f"unknown matcher {m}")
            sec = time.perf_counter() - t0
            checked, correct = match_precision(mt, ann, scale, radius)
            rows[m].append((len(mt), len(pairs), checked, correct, sec))
            print(f"{v.name:16s} {m:10s} {len(mt):6d} matches, {checked:5d} checked, "
                  f"precision {100 * correct / max(checked, 1):5.1f}%, {sec:5.1f} s", flush=True)
    print(f"\nover {len(videos)} clips")
    print("| matcher | matches per pair | checked | precision % | s/clip |\n|---|---|---|---|---|")
    for m, rs in rows.items():
        a = np.array(rs, np.float64)
        print(f"| {m} | {a[:, 0].sum() / a[:, 1].sum():.1f} | {int(a[:, 2].sum())} | "
              f"{100 * a[:, 3].sum() / max(a[:, 2].sum(), 1):.1f} | {a[:, 4].mean():.1f} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("what", choices=["flow", "matches"])
    ap.add_argument("--dataset", default=None)
    ap.add_argument("--videos", default=None)
    ap.add_argument("--methods", default=None)
    a = ap.parse_args()
    videos = list_videos(a.dataset or data_root() / "tapvid_davis_32f")
    if a.videos:
        videos = [v for v in videos if v.name in a.videos.split(",")]
    if a.what == "flow":
        bench_flow(videos, a.methods.split(",") if a.methods else list(FLOWS))
    else:
        bench_matches(videos, a.methods.split(",") if a.methods else ["sift", "orb", "dense-sift"])


if __name__ == "__main__":
    main()
