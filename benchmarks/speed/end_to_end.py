"""A video of N frames run end to end by ``ompp track`` as a user runs it: wall seconds
(start-up included), the stages' seconds from its log, the fit's steps, peak memory and the
scene's disk use, one row per length.

    python benchmarks/speed/end_to_end.py FRAMES_DIR --frames 5,100,300 [--preset cpu] \\
        [--threads 1] [--set FIELD=VALUE ...] [--grid 32] --work DIR --out F.json

N up to the source's length plays its first N frames; a longer N plays the source forwards
and backwards until N frames (a 300-frame video from a 100-frame one), as links to the
source's files in ``WORK/frames_N``. Each run starts from an empty work folder, so its
preparation is counted; each runs in a process of its own, so each peak is its own.
Minutes to hours: about 2 s of preparation per frame and the preset's steps at 0.3 s each
on one core.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

CHILD = r"""
import resource, subprocess, sys
rc = subprocess.run(sys.argv[1:]).returncode
print("PEAK_RSS_KB", resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, flush=True)
sys.exit(rc)
"""
"""Runs the command and prints its peak resident memory (this process's children only)."""

STAGES = re.compile(r"\[track\] (\d+) queries x (\d+) frames; prep ([\d.]+) s, fit ([\d.]+) s, "
                    r"track ([\d.]+) s")
STEPS = re.compile(r"\[fit\] step \d+/(\d+)")


def bounce(n_source: int, n: int) -> list[int]:
    """Source frame indices of an n-frame video played forwards and backwards:
    ``bounce(3, 7) == [0, 1, 2, 1, 0, 1, 2]``; the first n when n <= n_source."""
    if n_source < 2:
        raise ValueError(f"bounce: expected a source of at least 2 frames, found {n_source}")
    period = 2 * (n_source - 1)
    return [k % period if k % period < n_source else period - k % period for k in range(n)]


def video_of(source: Path, n: int, work: Path) -> Path:
    """``work/frames_N``: N frames from ``source``, linked (``bounce``)."""
    from data_prep.video import list_frames
    files = list_frames(source)
    out = work / f"frames_{n}"
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    for k, i in enumerate(bounce(len(files), n)):
        os.symlink(files[i].resolve(), out / f"{k:05d}{files[i].suffix}")
    return out


def run_one(frames: Path, n: int, args) -> dict:
    work = Path(args.work) / f"run_{n}"
    if work.exists():
        shutil.rmtree(work)
    cmd = [sys.executable, "-m", "ompp.cli", "track", str(frames), "--grid", str(args.grid),
           "--preset", args.preset, "--threads", str(args.threads), "--work", str(work),
           "--out", str(work / "tracks.npz")] + [a for s in args.set for a in ("--set", s)]
    env = dict(os.environ, OMP_NUM_THREADS=str(args.threads))
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", CHILD, *cmd], capture_output=True, text=True,
                       env=env)
    wall = time.perf_counter() - t0
    text = p.stdout + p.stderr
    if p.returncode != 0:
        raise SystemExit(f"{n} frames: ompp track failed ({p.returncode}):\n{text[-2000:]}")
    stages = STAGES.search(text)
    steps = STEPS.findall(text)
    scene = work / "scene"
    row = dict(frames=n, preset=args.preset, threads=args.threads, sets=args.set,
               wall_seconds=wall, prep_seconds=float(stages[3]), fit_seconds=float(stages[4]),
               track_seconds=float(stages[5]), queries=int(stages[1]),
               steps=int(steps[-1]) if steps else None,
               peak_rss_mb=int(re.search(r"PEAK_RSS_KB (\d+)", text)[1]) / 1024,
               scene_mb=sum(f.stat().st_size for f in scene.rglob("*") if f.is_file()) / 2**20)
    row["start_and_write_seconds"] = wall - row["prep_seconds"] - row["fit_seconds"] - \
        row["track_seconds"]
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("source", help="a folder of frames")
    ap.add_argument("--frames", default="5,100")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--grid", type=int, default=32, help="an N x N grid of queries on frame 0")
    ap.add_argument("--work", default="ompp-e2e-work")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    rows = []
    for n in (int(x) for x in args.frames.split(",")):
        row = run_one(video_of(Path(args.source), n, Path(args.work)), n, args)
        rows.append(row)
        print(f"[e2e] {n} frames ({row['steps']} steps): {row['wall_seconds']:.0f} s end to end "
              f"(prep {row['prep_seconds']:.0f}, fit {row['fit_seconds']:.0f}, track "
              f"{row['track_seconds']:.1f}, start-up and writing "
              f"{row['start_and_write_seconds']:.1f}); peak {row['peak_rss_mb']:.0f} MB, scene "
              f"{row['scene_mb']:.0f} MB", flush=True)
        if args.out:
            Path(args.out).write_text(json.dumps(dict(source=args.source, rows=rows), indent=1))


if __name__ == "__main__":
    main()
