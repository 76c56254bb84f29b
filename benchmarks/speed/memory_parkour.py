"""Peak memory of preparation and of fitting on a long clip (default: the 100-frame
davis_full/parkour), each stage in its own process so that each peak is its own.

    python benchmarks/speed/memory_parkour.py [--frames DIR] [--work DIR] [--preset cpu]

Prints, per stage, wall seconds and the peak resident set size (ru_maxrss of the child), and
the disk use of the scene folder.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

STAGE = r"""
import sys, torch
torch.set_num_threads(1)
from ompp.common.options import RunOptions
from ompp.config import preset
from data_prep.prepare import prepare_scene
from data_prep.scene import Scene
cfg = preset(sys.argv[2])
if sys.argv[1] == "prep":
    prepare_scene(sys.argv[3], sys.argv[4] + "/scene", cfg.prep)
else:
    from ompp.fit.training import fit
    fit(Scene(sys.argv[4] + "/scene"), cfg, sys.argv[4] + "/fit", RunOptions(device="cpu"))
import resource
print("PEAK_RSS_KB", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def disk_mb(folder: Path) -> float:
    return sum(f.stat().st_size for f in folder.rglob("*") if f.is_file()) / 2 ** 20


def main() -> None:
    from ompp.evaluation.datasets import data_root
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", default=None)
    ap.add_argument("--work", default="/tmp/ompp-memory-parkour")
    ap.add_argument("--preset", default="cpu")
    a = ap.parse_args()
    frames = a.frames or str(data_root() / "davis_full" / "parkour" / "frames")
    Path(a.work).mkdir(parents=True, exist_ok=True)
    rows = {}
    for stage in ("prep", "fit"):
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", STAGE, stage, a.preset, frames, a.work],
                             check=True, capture_output=True, text=True,
                             env={**os.environ, "OMP_NUM_THREADS": "1"}).stdout
        print(out[-2000:], flush=True)
        peak_kb = int(out.rsplit("PEAK_RSS_KB", 1)[1].split()[0])
        rows[stage] = dict(seconds=round(time.perf_counter() - t0, 1),
                           peak_rss_mb=round(peak_kb / 1024, 1))
        print(stage, rows[stage], flush=True)
    rows["scene_disk_mb"] = round(disk_mb(Path(a.work) / "scene"), 1)
    print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
