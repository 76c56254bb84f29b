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
    assert rc == 2 and "one of --queries FILE, --grid N or --dense FRAME" in err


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
                            str(tmp_path / "w"), "--out", str(tmp_path / "t" / "eval.json")],
                           capsys)
    assert rc == 0, err
    assert "MEAN" in out and "chained-flow" in out and "v1" in out
    import json
    saved = json.loads((tmp_path / "t" / "eval.json").read_text())
    assert set(saved["results"]) == {"v0", "v1"} and "AJ" in saved["results"]["v0"]["ompp"]
    assert "preset tiny" in saved["settings"]
    # the comparison's figures are in the JSON, and each video's tracks in its work folder
    assert "vs_chain/pass:1-3/fit/within_4" in saved["results"]["v0"]["ompp"]
    z = np.load(tmp_path / "w" / "v0" / "eval_tracks.npz")
    assert z["fit_confidence"].shape == z["fit_occluded"].shape
    # --against-chain prints it, from the same fits (resumed)
    rc, out, err = run_cli(["eval", str(tmp_path / "data"), "--preset", "tiny", "--work",
                            str(tmp_path / "w"), "--against-chain"], capsys)
    assert rc == 0, err
    assert "point by point" in out and out.count("pass:1-3") == 3     # two videos, the mean
    assert "positions cost" in out and "visibility costs" in out
    rc, out, err = run_cli(["eval", str(tmp_path / "data"), "--preset", "tiny", "--work",
                            str(tmp_path / "w"), "--against-chain", "--no-baseline"], capsys)
    assert rc == 2 and "without --no-baseline" in err


def test_entry_point_runs_as_a_module():
    r = subprocess.run([sys.executable, "-m", "ompp.cli", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "demo" in r.stdout


def test_iterations_flag_scales_the_schedules():
    from ompp.cli import build_config, parser
    from ompp.config import preset, with_iterations
    args = parser().parse_args(["eval", "data", "--iterations", "600"])
    cfg = build_config(args)
    assert cfg == with_iterations(preset("cpu"), 600)
    assert cfg.train.iterations == 600 and cfg.train.lr_step == 400
    assert cfg.loss.longterm_schedule == ((0, 1.0), (120, 0.1), (240, 0.01))


def _write_badja(video, folder, every=2):
    """A synthetic video as a BADJA-style clip: its true tracks as joints every few frames."""
    video.save(folder)
    (folder / "annotations.npz").unlink()
    idx = np.arange(0, video.frames.shape[0], every)
    np.savez(folder / "badja.npz", frame_idx=idx, joints_xy=video.points[:, idx].transpose(1, 0, 2),
             visible=~video.occluded[:, idx].T, seg_area=np.full(len(idx), 400.0),
             n_frames=video.frames.shape[0])


def test_badja_scoring_by_hand(tmp_path):
    from ompp.evaluation.badja import joint_queries, joint_scores, load_joint_video
    video = make_video(SyntheticSpec(width=64, height=48, n_frames=6, n_tracks=8, seed=0))
    _write_badja(video, tmp_path / "clip")
    v = load_joint_video(tmp_path / "clip")
    q, joints = joint_queries(v)
    assert len(q) == len(joints) and (q[:, 0] % 2 == 0).all()
    truth = video.points[joints].astype(np.float64)
    assert joint_scores(v, q, joints, truth)["delta_seg"] == pytest.approx(100.0)
    # 0.2 sqrt(400) = 4 px: off by 3 px is right, by 5 px wrong
    assert joint_scores(v, q, joints, truth + [3.0, 0.0])["delta_seg"] == pytest.approx(100.0)
    assert joint_scores(v, q, joints, truth + [5.0, 0.0])["delta_seg"] == pytest.approx(0.0)


def test_eval_reads_badja_clips_and_scores_long_videos_on_annotated_frames(tmp_path, capsys):
    video = make_video(SyntheticSpec(width=64, height=48, n_frames=8, n_tracks=20, seed=1))
    _write_badja(video, tmp_path / "badja" / "clip")
    rc, out, err = run_cli(["eval", str(tmp_path / "badja"), "--preset", "tiny", "--work",
                            str(tmp_path / "w")], capsys)
    assert rc == 0, err
    header = [line for line in out.splitlines() if line.startswith("video")][0]
    assert "delta_seg" in header and "chained-flow" in out
    # a longer video scored on its first frames against a shorter clip's annotations
    video.save(tmp_path / "full" / "clip")
    short = make_video(SyntheticSpec(width=64, height=48, n_frames=8, n_tracks=20, seed=1))
    (tmp_path / "truth" / "clip").mkdir(parents=True)
    np.savez(tmp_path / "truth" / "clip" / "annotations.npz", points=short.points[:, :5],
             occluded=short.occluded[:, :5], height=48, width=64)
    rc, out, err = run_cli(["eval", str(tmp_path / "full"), "--truth", str(tmp_path / "truth"),
                            "--preset", "tiny", "--work", str(tmp_path / "w2")], capsys)
    assert rc == 0, err
    assert "AJ_reid" in out and "MEAN" in out


def test_eval_frames_fits_the_first_frames_as_a_cut_clip_would_be(tmp_path, capsys):
    """``--frames 5`` of an 8-frame clip scores what the same clip cut to its first 5 frames
    scores (its truth cut alike), for TAP-Vid-style and BADJA-style clips."""
    import dataclasses
    import json
    video = make_video(SyntheticSpec(width=64, height=48, n_frames=8, n_tracks=20, seed=1))
    cut = dataclasses.replace(video, frames=video.frames[:5], points=video.points[:, :5],
                              occluded=video.occluded[:, :5])
    video.save(tmp_path / "full" / "clip")
    cut.save(tmp_path / "cut" / "clip")
    _write_badja(video, tmp_path / "badja_full" / "clip")
    _write_badja(cut, tmp_path / "badja_cut" / "clip")
    scores = {}
    for name, extra in (("full", ["--frames", "5"]), ("cut", []),
                        ("badja_full", ["--frames", "5"]), ("badja_cut", [])):
        rc, out, err = run_cli(["eval", str(tmp_path / name), "--preset", "tiny", "--work",
                                str(tmp_path / f"w_{name}"), "--out",
                                str(tmp_path / f"{name}.json"), *extra], capsys)
        assert rc == 0, err
        scores[name] = json.loads((tmp_path / f"{name}.json").read_text())["results"]["clip"]
        with np.load(tmp_path / f"w_{name}" / "clip" / "eval_tracks.npz") as z:
            assert z["fit_tracks"].shape[1] == 5 and (z["queries"][:, 0] < 5).all()
    for whole, part in (("full", "cut"), ("badja_full", "badja_cut")):
        for method in ("ompp", "chained-flow"):
            got, want = scores[whole][method], scores[part][method]
            for k in ("AJ", "delta_avg", "delta_seg"):
                if k in want:
                    assert got[k] == pytest.approx(want[k]), (whole, method, k)
    rc, out, err = run_cli(["eval", str(tmp_path / "full"), "--frames", "1"], capsys)
    assert rc != 0 and "--frames" in err and "at least 2" in err
