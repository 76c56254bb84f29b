"""Cost of Rerun logging during fitting, at the default logging interval.

    python benchmarks/speed/logging_overhead.py [--iterations 300] [--preset cpu]

Fits the demo's synthetic video twice from the same prepared scene, without and with a
recorder (scalars every step, a snapshot every ``LogConfig.every`` steps), on one thread, and
prints both fit times, the overhead in percent and the recording's size.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import torch

from ompp.common.options import RunOptions
from data_prep.prepare import prepare_scene
from data_prep.synthetic import SyntheticSpec, make_video
from ompp.config import preset
from ompp.fit.training import fit
from ompp.viz.recording import Recorder


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--preset", default="cpu")
    a = ap.parse_args()
    torch.set_num_threads(1)
    cfg = preset(a.preset)
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, iterations=a.iterations,
                                                             checkpoint_every=0))
    with tempfile.TemporaryDirectory() as d:
        scene = prepare_scene(make_video(SyntheticSpec()).frames, Path(d) / "scene", cfg.prep,
                              log=lambda m: None)
        times = {}
        for mode in ("off", "on", "off again"):
            rec = Recorder.to_file(Path(d) / "fit.rrd", cfg.log) if mode == "on" else None
            t0 = time.perf_counter()
            fit(scene, cfg, None, RunOptions(log=lambda m: None, recorder=rec))
            if rec is not None:
                rec.close()
            times[mode] = time.perf_counter() - t0
            print(f"logging {mode:9s}: fit {times[mode]:.1f} s", flush=True)
        base = (times["off"] + times["off again"]) / 2
        size = (Path(d) / "fit.rrd").stat().st_size / 2 ** 20
    print(f"{a.iterations} steps, snapshot every {cfg.log.every}: overhead "
          f"{100 * (times['on'] - base) / base:.1f}% of fitting time; recording {size:.1f} MiB")


if __name__ == "__main__":
    main()
