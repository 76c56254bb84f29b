import subprocess
import sys

import numpy as np
import pytest

from data_prep.synthetic import SyntheticSpec, make_video
from data_prep.video import write_video
from ompp.cli import main


@pytest.fixture(scope="module")
def tiny_video(tmp_path_factory):
    d = tmp_path_factory.mktemp("video")
    v = make_video(SyntheticSpec(width=64, height=48, n_frames=5, n_tracks=20, seed=4))
    write_video(d / "clip.mp4", v.frames)
    v.save(d / "folder")
    return d


def run_cli(args, capsys):
    rc = main(args)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_track_on_a_five_frame_video(tiny_video, tmp_path, capsys):
    q = tmp_path / "q.csv"
    q.write_text("t, x, y\n0, 10, 12\n4, 30.5, 20\n2, 63, 47\n")
    out = tmp_path / "tracks.npz"
    rc, stdout, err = run_cli(["track", str(tiny_video / "clip.mp4"), "--queries", str(q), "--out",
                               str(out), "--preset", "tiny", "--seed", "3",
                               "--overlay", str(tmp_path / "o.mp4")], capsys)
    assert rc == 0, err
    z = np.load(out)
    assert z["tracks"].shape == (3, 5, 2) and z["tracks"].dtype == np.float32
    assert z["occluded"].shape == (3, 5) and z["occluded"].dtype == bool
    assert np.allclose(z["queries"], [[0, 10, 12], [4, 30.5, 20], [2, 63, 47]])
    assert np.allclose(z["tracks"][0, 0], [10, 12]) and np.allclose(z["tracks"][1, 4], [30.5, 20])
    assert "[prep]" in stdout and "[fit]" in stdout
    assert (tmp_path / "o.mp4").stat().st_size > 0
    # a rerun reuses the caches and the finished fit
    rc, stdout, _ = run_cli(["track", str(tiny_video / "clip.mp4"), "--queries", str(q), "--out",
                             str(out), "--preset", "tiny", "--seed", "3"], capsys)
    assert rc == 0 and "cached" in stdout and "resumed" in stdout


def test_dense_tracking_of_every_pixel_of_a_frame(tiny_video, tmp_path, capsys):
    out = tmp_path / "dense.npz"
    rc, stdout, err = run_cli(["track", str(tiny_video / "folder" / "frames"), "--dense", "2",
                               "--dense-stride", "3", "--out", str(out), "--preset", "tiny"],
                              capsys)
    assert rc == 0, err
    z = np.load(out)
    rows, cols = z["grid_shape"]
    assert (rows, cols) == (16, 22) and z["tracks"].shape == (16 * 22, 5, 2)
    q = z["queries"]   # row-major grid of frame 2, every 3rd pixel
    assert (q[:, 0] == 2).all() and np.allclose(q[cols + 1, 1:], [3, 3])
    assert np.allclose(z["tracks"][:, 2], q[:, 1:])
    rc, _, err = run_cli(["track", str(tiny_video / "clip.mp4"), "--out", str(out)], capsys)
    assert rc == 2 and "either --queries FILE or --dense FRAME" in err


def test_track_on_a_frame_folder_with_npy_queries(tiny_video, tmp_path, capsys):
    q = tmp_path / "q.npy"
    np.save(q, np.array([[1, 5.0, 5.0]]))
    rc, _, err = run_cli(["track", str(tiny_video / "folder" / "frames"), "--queries", str(q),
                          "--out", str(tmp_path / "t.npz"), "--preset", "tiny"], capsys)
    assert rc == 0, err


@pytest.mark.parametrize("case, expected", [
    ("unreadable", "could not be read"),
    ("empty", "holds no frames"),
    ("outside_frame", "outside the 64x48 frame"),
    ("outside_video", "expected an integer in [0, 4]"),
    ("bad_queries", "could not be parsed"),
    ("missing", "does not exist"),
])
def test_bad_input_is_one_line_error(case, expected, tiny_video, tmp_path, capsys):
    video = str(tiny_video / "clip.mp4")
    q = tmp_path / "q.txt"
    q.write_text("0 10 10\n")
    if case == "unreadable":
        video = str(tmp_path / "broken.mp4")
        (tmp_path / "broken.mp4").write_bytes(b"\x00garbage")
    elif case == "empty":
        (tmp_path / "empty").mkdir()
        video = str(tmp_path / "empty")
    elif case == "outside_frame":
        q.write_text("0 70 10\n")
    elif case == "outside_video":
        q.write_text("5 10 10\n")
    elif case == "bad_queries":
        q.write_text("0 ten 10\n")
    elif case == "missing":
        video = str(tmp_path / "nope")
    rc, _, err = run_cli(["track", video, "--queries", str(q), "--out",
                          str(tmp_path / "t.npz"), "--preset", "tiny"], capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ompp: error:") and expected in lines[0], err
    assert "Traceback" not in err


def test_eval_on_a_synthetic_dataset(tmp_path, capsys):
    for k in range(2):
        make_video(SyntheticSpec(width=64, height=48, n_frames=6, n_tracks=20, seed=k)).save(
            tmp_path / "data" / f"v{k}")
    rc, out, err = run_cli(["eval", str(tmp_path / "data"), "--preset", "tiny", "--work",
                            str(tmp_path / "w")], capsys)
    assert rc == 0, err
    assert "MEAN" in out and "chained-flow" in out and "v1" in out


def test_entry_point_runs_as_a_module():
    r = subprocess.run([sys.executable, "-m", "ompp.cli", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "demo" in r.stdout
