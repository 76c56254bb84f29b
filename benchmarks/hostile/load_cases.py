"""Load and concurrency, as issue 22 asks: many videos, a worker killed, runs side by side.

    python benchmarks/hostile/load_cases.py [--videos 20] [--code DIR]

1. ``ompp track-many --jobs 2`` and ``ompp eval --jobs 2`` over ``--videos`` tiny videos;
   one worker is killed with ``kill -9`` mid-fit and one video's frames are damaged. It
   prints how many finished, what the killed and the damaged ones report, whether a rerun
   finishes the rest, and whether every output equals the serial run's.
2. Ten ``ompp track`` processes on ten work folders at once, and two on one work folder:
   exit codes, tracebacks, leftover temporary files, and whether the outputs agree.

Everything runs on one torch thread per process in a temporary folder; ``--code`` picks
the checkout (``PYTHONPATH``), so the same script measures an older commit.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

MAIN = "import sys; from ompp.cli import main; sys.exit(main(sys.argv[1:]))"
COMMON = ["--preset", "tiny", "--seed", "3", "--set", "train.iterations=120", "--set",
          "train.checkpoint_every=10"]


def make_videos(root: Path, n: int, code: Path) -> list[Path]:
    script = ("import sys; from pathlib import Path\n"
              "from data_prep.synthetic import SyntheticSpec, make_video\n"
              f"for k in range({n}):\n"
              "    make_video(SyntheticSpec(width=64, height=48, n_frames=5, n_tracks=10, "
              f"seed=20 + k)).save(Path({str(root)!r}) / f'v{{k:02d}}')\n")
    subprocess.run([sys.executable, "-P", "-c", script], check=True,
                   env=dict(os.environ, PYTHONPATH=str(code)))
    return [root / f"v{k:02d}" for k in range(n)]


def popen(args, code: Path, **kw):
    env = dict(os.environ, PYTHONPATH=str(code), OMP_NUM_THREADS="1")
    # -P: "python -c" would otherwise put the current folder (a checkout, perhaps another
    # one) ahead of PYTHONPATH
    return subprocess.Popen([sys.executable, "-P", "-c", MAIN, *map(str, args)], env=env,
                            text=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, **kw)


def kill_when_fitting(work: Path, timeout: float = 600) -> str:
    deadline = time.time() + timeout
    while time.time() < deadline and not list((work / "fit").glob("checkpoint*.pt")):
        time.sleep(0.1)
    try:
        pid = int((work / ".ompp.lock").read_text())
    except (OSError, ValueError):
        return "no worker found to kill"
    os.kill(pid, signal.SIGKILL)
    return f"killed pid {pid} with kill -9"


def summary(text: str) -> list[str]:
    keep = ("FAILED", "videos tracked", "Traceback", "MEAN", "failed:")
    return [ln.strip()[:160] for ln in text.splitlines() if any(k in ln for k in keep)]


def many(code: Path, root: Path, n: int) -> None:
    videos = make_videos(root / "in", n, code)
    damaged = videos[n // 2] / "frames" / "00002.png"
    good = damaged.read_bytes()
    damaged.write_bytes(good[:50])
    q = root / "q.txt"
    q.write_text("0 10 10\n2 30 20\n")
    out = root / "out"
    frames = [v / "frames" for v in videos]
    t0 = time.perf_counter()
    run = popen(["track-many", *frames, "--out", out, "--jobs", "2", "--queries", q, *COMMON],
                code)
    print(f"track-many over {n} videos, --jobs 2: {kill_when_fitting(out / 'v01_work')} "
          f"(v01, mid-fit); v{n // 2:02d} has a cut frame")
    text, _ = run.communicate()
    print(f"  exit {run.returncode} after {time.perf_counter() - t0:.0f} s")
    for ln in summary(text):
        print("  " + ln)
    damaged.write_bytes(good)   # the user repairs the video
    again = popen(["track-many", *frames, "--out", out, "--jobs", "2", "--queries", q,
                   *COMMON], code)
    text, _ = again.communicate()
    resumed = sum("resumed from step" in ln for ln in text.splitlines())
    print(f"  rerun: exit {again.returncode}; {resumed} video(s) resumed from a checkpoint; "
          + "; ".join(summary(text)))
    same = 0
    for v in videos:
        serial = root / "serial" / f"{v.name}.npz"
        popen(["track", v / "frames", "--out", serial, "--work", root / "serial" / v.name,
               "--queries", q, *COMMON], code).communicate()
        same += bool(serial.exists() and (out / f"{v.name}.npz").exists() and np.array_equal(
            np.load(serial)["tracks"], np.load(out / f"{v.name}.npz")["tracks"]))
    print(f"  outputs equal to the serial run's: {same} of {n}")

    work = root / "eval_work"
    t0 = time.perf_counter()
    damaged.write_bytes(good[:50])
    ev = popen(["eval", root / "in", "--work", work, "--jobs", "2", "--no-baseline", *COMMON],
               code)
    print(f"eval over {n} videos, --jobs 2: {kill_when_fitting(work / 'v01')} (v01)")
    text, _ = ev.communicate()
    print(f"  exit {ev.returncode} after {time.perf_counter() - t0:.0f} s")
    for ln in summary(text):
        print("  " + ln)
    damaged.write_bytes(good)
    again = popen(["eval", root / "in", "--work", work, "--jobs", "2", "--no-baseline",
                   *COMMON], code)
    text2, _ = again.communicate()
    serial = popen(["eval", root / "in", "--work", root / "eval_serial", "--no-baseline",
                    *COMMON], code)
    text3, _ = serial.communicate()

    def rows(t):
        return [ln.rsplit(maxsplit=1)[0] for ln in t.splitlines()
                if ln.startswith(("v", "MEAN")) and "ompp" in ln]
    print(f"  rerun: exit {again.returncode}; table equal to the serial run's "
          f"(seconds column aside): {rows(text2) == rows(text3) and bool(rows(text3))}")


def side_by_side(code: Path, root: Path) -> None:
    v = make_videos(root / "one", 1, code)[0] / "frames"
    q = root / "q1.txt"
    q.write_text("0 10 10\n")
    args = ["track", v, "--queries", q, "--preset", "tiny", "--set", "train.iterations=40"]
    t0 = time.perf_counter()
    procs = [popen(args + ["--out", root / f"t{i}.npz", "--work", root / f"w{i}"], code)
             for i in range(10)]
    procs += [popen(args + ["--out", root / f"s{i}.npz", "--work", root / "shared"], code)
              for i in range(2)]
    texts = [p.communicate()[0] for p in procs]
    rcs = [p.returncode for p in procs]
    tracebacks = sum("Traceback" in t for t in texts)
    tmp = [str(p) for p in root.rglob("*") if ".tmp" in p.name]
    ten = [np.load(root / f"t{i}.npz")["tracks"] for i in range(10) if rcs[i] == 0]
    agree = all(np.array_equal(t, ten[0]) for t in ten) if ten else False
    print(f"ten track runs on ten work folders and two on one, at once "
          f"({time.perf_counter() - t0:.0f} s): exit codes {rcs[:10]} and {rcs[10:]}, "
          f"{tracebacks} traceback(s), {len(tmp)} temporary file(s) left, the ten outputs "
          f"{'agree' if agree else 'differ'}")
    for t, rc in zip(texts[10:], rcs[10:]):
        if rc:
            print("  refused: " + t.strip().splitlines()[-1][:160])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--videos", type=int, default=20)
    ap.add_argument("--code", type=Path, default=Path(__file__).resolve().parents[2])
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="ompp-load-") as d:
        many(args.code.resolve(), Path(d), args.videos)
        side_by_side(args.code.resolve(), Path(d))
    return 0


if __name__ == "__main__":
    sys.exit(main())
