"""Issue 42's length benchmarks: the forwards-and-backwards video of ``end_to_end.py`` by
hand, and ``budget_curve.py`` fitting each (video, length, steps) once, resuming after."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "accuracy"

from data_prep.synthetic import SyntheticSpec, make_video  # noqa: E402


def test_a_long_video_plays_its_source_forwards_and_backwards(tmp_path):
    from benchmarks.speed.end_to_end import bounce, video_of
    assert bounce(3, 7) == [0, 1, 2, 1, 0, 1, 2]
    assert bounce(5, 3) == [0, 1, 2]
    frames = bounce(100, 300)
    assert len(frames) == 300 and frames[99:101] == [99, 98] and frames[198:200] == [0, 1]
    assert all(abs(a - b) == 1 for a, b in zip(frames, frames[1:]))   # no jump anywhere
    with pytest.raises(ValueError, match="at least 2 frames"):
        bounce(1, 4)
    make_video(SyntheticSpec(width=32, height=24, n_frames=4, n_tracks=4, seed=0)).save(
        tmp_path / "src")
    out = video_of(tmp_path / "src" / "frames", 9, tmp_path / "w")
    assert sorted(p.name for p in out.iterdir())[-1] == "00008.png"
    assert (out / "00006.png").resolve() == (tmp_path / "src" / "frames" / "00000.png").resolve()


def test_the_budget_curve_fits_each_point_once(tmp_path):
    make_video(SyntheticSpec(width=48, height=32, n_frames=6, n_tracks=12, seed=2)).save(
        tmp_path / "data" / "clip")
    cmd = [sys.executable, str(BENCH / "budget_curve.py"), str(tmp_path / "data"), "--videos",
           "clip", "--lengths", "4,99", "--steps", "3", "--per-frame", "--preset", "tiny",
           "--work", str(tmp_path / "w"), "--out", str(tmp_path / "curve.json")]
    first = subprocess.run(cmd, capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    rows = json.loads((tmp_path / "curve.json").read_text())["rows"]
    # 4 frames cut from 6, and 99 meaning the whole video; steps per frame x frames
    assert [(r["frames"], r["steps"]) for r in rows] == [(4, 12), (6, 18)]
    assert all("AJ" in r and "AJ" in r["chain"] for r in rows)
    again = subprocess.run(cmd, capture_output=True, text=True)
    assert again.returncode == 0 and "[budget]" not in again.stdout     # nothing refitted
    plot = subprocess.run([sys.executable, str(BENCH / "budget_curve.py"), "--plot",
                           str(tmp_path / "curve.json"), "--figure", str(tmp_path / "c.png")],
                          capture_output=True, text=True)
    assert plot.returncode == 0 and (tmp_path / "c.png").stat().st_size > 10_000
