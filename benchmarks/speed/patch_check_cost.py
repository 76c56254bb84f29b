"""What the patch test (``prep.flow.patch_min_ncc``) adds to the flow stage: a pair's two
dense patch tests (one per direction) against its two DIS flows, side by side in one run
on frames 0 and 3 of a clip.

    python benchmarks/speed/patch_check_cost.py [FRAMES_DIR] [--repeat 5]

FRAMES_DIR: a folder of frames (default: tapvid_davis_32f/parkour/frames in the data
folder, else a synthetic 854x480 video).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from data_prep.flow import flow_estimator
from data_prep.patch_check import patch_ncc_map
from ompp.config import preset
from ompp.evaluation.datasets import data_root


def _frames(folder: Path | None) -> np.ndarray:
    from data_prep.video import read_video
    folder = folder or data_root() / "tapvid_davis_32f" / "parkour" / "frames"
    if folder.is_dir():
        return read_video(folder)[:4]
    from data_prep.synthetic import SyntheticSpec, make_video
    return make_video(SyntheticSpec(width=854, height=480, n_frames=4, seed=0)).frames


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("frames", type=Path, nargs="?", default=None)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args(argv)
    f = _frames(a.frames)
    cfg = preset("cpu").prep.flow
    estimate = flow_estimator(cfg, "cpu")
    h = f.shape[1]
    radius = max(1, round(cfg.patch_radius_px * h / 480))
    flow = estimate(f[0], f[3])
    back = estimate(f[3], f[0])
    flows, tests = "DIS flows of a pair (both directions)", "patch tests of a pair (both)"
    timings = {flows: [], tests: []}
    for _ in range(a.repeat):     # interleaved, so load changes hit both alike
        t0 = time.perf_counter()
        estimate(f[0], f[3])
        estimate(f[3], f[0])
        t1 = time.perf_counter()
        patch_ncc_map(f[0], f[3], flow, radius)
        patch_ncc_map(f[3], f[0], back, radius)
        t2 = time.perf_counter()
        timings[flows].append(t1 - t0)
        timings[tests].append(t2 - t1)
    med = {k: float(np.median(v)) for k, v in timings.items()}
    print(f"frames {f.shape[2]}x{h}, median of {a.repeat}:")
    for k, v in med.items():
        print(f"  {k}: {v * 1000:.0f} ms")
    print(f"  patch tests / flows: {med[tests] / med[flows]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
