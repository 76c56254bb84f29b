"""AJ and time of the demo's synthetic video under candidate settings: the measurements
behind the ``demo`` preset and the demo's 16 frames
(benchmarks/results/fresh_machine/measurements.md).

    python benchmarks/accuracy/demo_settings.py NAME FRAMES STEPS \\
        ['{"prep.flow.dis_finest_scale": 0}']

One torch thread; prints AJ / delta_avg / OA on the strided queries and the seconds of
preparation, fit and tracking. Run candidates side by side in one session to compare
their times.
"""
from __future__ import annotations

import json
import sys
import tempfile
import time

import torch

from data_prep.synthetic import SyntheticSpec, make_video
from ompp.common.progress import progress_mode
from ompp.config import preset, with_fields, with_iterations
from ompp.evaluation.datasets import load_annotated
from ompp.evaluation.evaluate import score
from ompp.evaluation.metrics import Truth, strided_queries
from ompp.common.options import RunOptions
from ompp.run.pipeline import run_tracker


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    name, frames, steps = argv[0], int(argv[1]), int(argv[2])
    settings = json.loads(argv[3]) if len(argv) > 3 else {}
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        folder = make_video(SyntheticSpec(n_frames=frames)).save(f"{d}/video")
        ann = load_annotated(folder)
        q, gt, occ = strided_queries(ann.points, ann.occluded)
        cfg = with_fields(with_iterations(preset("cpu"), steps), settings)
        with progress_mode("off"):
            res = run_tracker(folder / "frames", q, cfg, f"{d}/work",
                              RunOptions(log=lambda m: None))
    m = score(Truth(q, gt, occ, ann.width, ann.height), res.tracks, res.occluded, "strided")
    print(name, frames, steps, settings,
          f"AJ {m.AJ:.1f} delta {m.delta_avg:.1f} OA {m.OA:.1f}",
          {k: round(v) for k, v in res.seconds.as_dict().items()},
          f"total {time.perf_counter() - t0:.0f} s", flush=True)


if __name__ == "__main__":
    main()
