"""How wrong the consecutive-frame flow is at the annotated points, and how much of the wrong
flow passes the cycle check into the fit's supervision.

For each clip of an annotated data set and each pair of consecutive frames (t, t+1), every
ground-truth point visible in both is looked up in the DIS flow from t to t+1 (bilinear at
its annotated position, as the fit samples it) and compared with the annotated motion. The
fit cannot be better than its flow where the cycle check lets a wrong flow through: such
pixels teach the model the wrong motion. Errors are in pixels at 480 rows.

    python benchmarks/accuracy/flow_error_on_truth.py ../shared/data/tapvid_davis_32f \
        --out benchmarks/results/flow_error_on_truth.json
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from data_prep.flow import DIS_PRESETS, cycle_mask, flow_estimator, to_gray, warp_sample
from data_prep.video import list_frames, read_frame
from ompp.config import preset
from ompp.evaluation.datasets import list_videos, load_annotated


def dis_variant(preset_name: str, params: dict[str, int]):
    """DIS at ``preset_name`` with some of its parameters changed (OpenCV's setter names
    without ``set``: PatchSize, PatchStride, FinestScale, GradientDescentIterations,
    VariationalRefinementIterations)."""
    def estimate(a, b):
        dis = cv2.DISOpticalFlow_create(DIS_PRESETS[preset_name])
        for name, value in params.items():
            getattr(dis, "set" + name)(value)
        return dis.calc(to_gray(a), to_gray(b), None)
    return estimate


def clip_errors(video, flow_cfg, flow=None):
    frames = np.stack([read_frame(p) for p in list_frames(video.frames_dir)])
    h, w = frames.shape[1:3]
    # the annotations are in their own (width, height); the flow in the frames' pixels
    sx, sy = w / video.width, h / video.height
    pts = video.points * np.array([sx, sy])
    vis = ~video.occluded
    flow = flow or flow_estimator(flow_cfg)
    to480 = 480.0 / h
    err, motion, kept = [], [], []
    for t in range(frames.shape[0] - 1):
        both = vis[:, t] & vis[:, t + 1]
        if not both.any():
            continue
        fwd = flow(frames[t], frames[t + 1])
        bwd = flow(frames[t + 1], frames[t])
        ok = cycle_mask(fwd, bwd, flow_cfg.cycle_threshold_px)
        xy = pts[both, t].astype(np.float32)
        pred = warp_sample(fwd, xy[:, None, :]).reshape(-1, 2)
        true = pts[both, t + 1] - pts[both, t]
        err.append(np.linalg.norm(pred - true, axis=1) * to480)
        motion.append(np.linalg.norm(true, axis=1) * to480)
        xi = np.clip(np.round(xy[:, 0]).astype(int), 0, w - 1)
        yi = np.clip(np.round(xy[:, 1]).astype(int), 0, h - 1)
        kept.append(ok[yi, xi])
    return np.concatenate(err), np.concatenate(motion), np.concatenate(kept)


def summary(err, motion, kept, bad_px):
    bad = err > bad_px
    fast = motion > 16
    return {
        "pairs_points": int(err.size),
        "median_error_px": round(float(np.median(err)), 2),
        "share_wrong": round(float(bad.mean()), 4),
        "share_wrong_kept_by_check": round(float((bad & kept).mean()), 4),
        "check_keeps_of_wrong": round(float(kept[bad].mean()) if bad.any() else 0.0, 4),
        "share_fast": round(float(fast.mean()), 4),
        "share_wrong_among_fast": round(float(bad[fast].mean()) if fast.any() else 0.0, 4),
        "share_wrong_among_slow": round(float(bad[~fast].mean()) if (~fast).any() else 0.0, 4),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--bad-px", type=float, default=8.0,
                    help="an error above this many pixels (at 480 rows) counts as wrong")
    ap.add_argument("--dis", nargs="*", default=[], metavar="NAME=INT",
                    help="DIS parameters to change, e.g. PatchSize=12 PatchStride=4")
    ap.add_argument("--clips", nargs="*", help="only these clips")
    ap.add_argument("--out")
    a = ap.parse_args(argv)
    flow_cfg = preset(a.preset).prep.flow
    params = {k: int(v) for k, v in (item.split("=", 1) for item in a.dis)}
    flow = dis_variant(flow_cfg.dis_preset, params) if params else None
    rows = {}
    for folder in list_videos(a.dataset):
        if a.clips and folder.name not in a.clips:
            continue
        video = load_annotated(folder)
        rows[video.name] = summary(*clip_errors(video, flow_cfg, flow), a.bad_px)
        print(video.name, rows[video.name], flush=True)
    text = json.dumps({"dataset": str(a.dataset), "preset": a.preset, "bad_px": a.bad_px,
                       "flow": flow_cfg.method, "dis_preset": flow_cfg.dis_preset,
                       "dis_params": params,
                       "clips": rows}, indent=1)
    if a.out:
        Path(a.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
