"""Nothing silently wrong, nothing lost, no traceback (issue 12): each case one test."""

import dataclasses
import os
import signal
import subprocess
import sys

import cv2
import numpy as np
import pytest
import torch

from data_prep.synthetic import SyntheticSpec, make_video
from data_prep.video import list_frames, read_video
from ompp.checkpoint import previous_path
from ompp.cli import main
from ompp.errors import FitInterrupted, OmppInputError
from ompp.outputs import atomic_output, check_output
from ompp.queries import load_queries
from ompp.training import fit, fit_fingerprint
from ompp.workdir import LOCK_NAME, work_folder


def short(cfg, iterations, **train):
    fields = dict(iterations=iterations, pairs_per_batch=8, points_per_pair=128,
                  curriculum_every=10, checkpoint_every=20, checkpoint_seconds=0)
    return dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, **{**fields, **train}))


@pytest.fixture(scope="module")
def tiny_video(tmp_path_factory):
    d = tmp_path_factory.mktemp("video")
    v = make_video(SyntheticSpec(width=64, height=48, n_frames=5, n_tracks=20, seed=4))
    v.save(d / "folder")
    return d / "folder" / "frames"


def one_line_error(args, capsys, expected, rc=2):
    got = main(args)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert got == rc and len(lines) == 1 and lines[0].startswith("ompp: error:"), err
    assert expected in lines[0], err


# ---- wrong results with no error ----------------------------------------------------

def test_savetxt_queries_keep_their_first_row(tmp_path):
    p = tmp_path / "q.txt"
    np.savetxt(p, np.array([[0, 10, 20], [1, 5, 6]], float))
    assert np.allclose(load_queries(p), [[0, 10, 20], [1, 5, 6]])
    p.write_text("t, x, y\n0, 1, 2\n")
    assert np.allclose(load_queries(p), [[0, 1, 2]])


def test_nan_first_row_is_rejected_not_dropped(tiny_video, tmp_path, capsys):
    q = tmp_path / "q.txt"
    q.write_text("nan 10 20\n0 5 5\n")
    assert np.isnan(load_queries(q)[0, 0])
    one_line_error(["track", str(tiny_video), "--queries", str(q), "--out",
                    str(tmp_path / "t.npz"), "--preset", "tiny"], capsys, "NaN")
    assert not (tmp_path / "t_work").exists()   # found before any preparation


def test_zero_byte_npy_queries(tiny_video, tmp_path, capsys):
    q = tmp_path / "q.npy"
    q.write_bytes(b"")
    one_line_error(["track", str(tiny_video), "--queries", str(q), "--out",
                    str(tmp_path / "t.npz"), "--preset", "tiny"], capsys, "could not be parsed")


def test_truncated_jpeg_fails_loudly(tmp_path):
    img = (np.random.default_rng(0).random((48, 64, 3)) * 255).astype(np.uint8)
    for k in range(3):
        cv2.imwrite(str(tmp_path / f"{k:03d}.jpg"), img)
    data = (tmp_path / "001.jpg").read_bytes()
    (tmp_path / "001.jpg").write_bytes(data[: len(data) // 2])
    with pytest.raises(OmppInputError, match="001.jpg.*truncated"):
        read_video(tmp_path)


def test_frames_sort_by_their_numbers(tmp_path):
    for k in range(1, 13):
        img = np.full((8, 8, 3), k * 10, np.uint8)
        cv2.imwrite(str(tmp_path / f"frame_{k}.png"), img)
    assert [f.name for f in list_frames(tmp_path)][:3] == ["frame_1.png", "frame_2.png",
                                                          "frame_3.png"]
    frames = read_video(tmp_path)
    assert [int(f[0, 0, 0]) for f in frames] == [k * 10 for k in range(1, 13)]


@pytest.mark.parametrize("names, expected", [
    (["1.png", "01.png"], "same frame number"),
    (["left_1.png", "right_1.png"], "more than one pattern"),
])
def test_ambiguous_frame_names_are_refused(tmp_path, names, expected):
    for n in names:
        cv2.imwrite(str(tmp_path / n), np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(OmppInputError, match=expected):
        list_frames(tmp_path)


def test_outputs_inside_the_input_folder_keep_its_fingerprint(tiny_video):
    from data_prep.prepare import source_fingerprint
    before = source_fingerprint(tiny_video)
    (tiny_video / "tracks.npz").write_bytes(b"x")
    (tiny_video / "tracks_work").mkdir()
    try:
        assert source_fingerprint(tiny_video) == before
    finally:
        (tiny_video / "tracks.npz").unlink()
        (tiny_video / "tracks_work").rmdir()


# ---- data loss ------------------------------------------------------------------------

def test_failed_write_keeps_the_previous_output(tmp_path):
    out = tmp_path / "t.npz"
    np.savez(out, a=np.arange(3))
    with pytest.raises(RuntimeError):
        with atomic_output(out) as tmp:
            tmp.write_bytes(b"half a file")
            raise RuntimeError("disk full")
    assert np.array_equal(np.load(out)["a"], np.arange(3))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.npz"]


# ---- tracebacks become one line -------------------------------------------------------

@pytest.mark.parametrize("extra, expected", [
    (["--threads", "-1"], "argument --threads: expected at least 1"),
    (["--threads", "0"], "argument --threads: expected at least 1"),
    (["--device", "gpu"], "expected auto, cpu or cuda"),
    (["--seed", "-5"], "expected a seed in"),
    (["--seed", "99999999999999999999"], "expected a seed in"),
    (["--jobs", "0"], "argument --jobs: expected at least 1"),
])
def test_bad_options_are_one_line(tiny_video, tmp_path, capsys, extra, expected):
    q = tmp_path / "q.txt"
    q.write_text("0 10 10\n")
    if extra[0] == "--jobs":
        args = ["track-many", str(tiny_video), "--queries", str(q), "--out", str(tmp_path),
                "--preset", "tiny", "--jobs", "0"]
    else:
        args = ["track", str(tiny_video), "--queries", str(q), "--out",
                str(tmp_path / "t.npz"), "--preset", "tiny"] + extra
    one_line_error(args, capsys, expected)


@pytest.mark.parametrize("case, expected", [
    ("work_is_file", "is a file: expected a folder"),
    ("out_is_folder", "is a folder"),
    ("out_under_file", "which is a file"),
    ("rrd_under_file", "which is a file"),
    ("overlay_wrong_suffix", "expected a file ending in .mp4"),
    ("out_unwritable", "cannot write"),
])
def test_bad_output_paths_fail_before_any_work(tiny_video, tmp_path, capsys, case, expected):
    q = tmp_path / "q.txt"
    q.write_text("0 10 10\n")
    (tmp_path / "file").write_text("x")
    out, extra = tmp_path / "t.npz", []
    if case == "work_is_file":
        extra = ["--work", str(tmp_path / "file")]
    elif case == "out_is_folder":
        out = tmp_path / "d.npz"
        out.mkdir()
    elif case == "out_under_file":
        out = tmp_path / "file" / "t.npz"
    elif case == "rrd_under_file":
        extra = ["--rrd", str(tmp_path / "file" / "r.rrd")]
    elif case == "overlay_wrong_suffix":
        extra = ["--overlay", str(tmp_path / "o.gif")]
    elif case == "out_unwritable":
        out = "/proc/ompp-test/t.npz"   # not writable even by root
    one_line_error(["track", str(tiny_video), "--queries", str(q), "--out", str(out),
                    "--preset", "tiny"] + extra, capsys, expected)
    assert not (tmp_path / "t_work").exists()


def test_check_output_accepts_new_folders(tmp_path):
    assert check_output(tmp_path / "a" / "b" / "t.npz", "--out", ".npz").name == "t.npz"


def test_broken_checkpoints_are_moved_aside(small_scene, small_cfg, tmp_path):
    cfg = short(small_cfg, 20)
    for content in (b"", b"\x00garbage" * 100):
        d = tmp_path / f"w{len(content)}"
        d.mkdir()
        (d / "checkpoint.pt").write_bytes(content)
        logs = []
        res = fit(small_scene, cfg, d, log=logs.append)
        assert res.resumed_from == 0 and len(res.history) == 20
        assert any("does not load" in m for m in logs), logs
        assert any(p.name.startswith("checkpoint.pt.broken-") for p in d.iterdir())


def test_truncated_checkpoint_falls_back_to_the_previous_one(small_scene, small_cfg, tmp_path):
    cfg = short(small_cfg, 40)
    fit(small_scene, short(small_cfg, 40), tmp_path, log=lambda m: None)
    ck = tmp_path / "checkpoint.pt"
    assert previous_path(ck).exists()   # the checkpoint of step 20
    data = ck.read_bytes()
    ck.write_bytes(data[: len(data) // 2])
    logs = []
    res = fit(small_scene, cfg, tmp_path, log=logs.append)
    assert res.resumed_from == 20 and any("previous checkpoint" in m for m in logs), logs


def test_disk_full_at_a_checkpoint_keeps_the_fit(small_scene, small_cfg, tmp_path,
                                                 monkeypatch):
    import ompp.checkpoint as ck

    def full(*a, **k):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(ck.torch, "save", full)
    logs = []
    res = fit(small_scene, short(small_cfg, 25), tmp_path, log=logs.append)
    assert len(res.history) == 25
    assert any("not written (No space left on device)" in m for m in logs)
    assert not [p for p in tmp_path.iterdir() if ".tmp" in p.name]


def test_work_folder_lock(tmp_path):
    w = tmp_path / "work"
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        w.mkdir()
        (w / LOCK_NAME).write_text(str(sleeper.pid))
        with pytest.raises(OmppInputError, match=f"in use by process {sleeper.pid}"):
            with work_folder(w, log=lambda m: None):
                pass
    finally:
        sleeper.kill()
        sleeper.wait()
    logs = []   # the owner is gone: its lock is taken over
    with work_folder(w, log=logs.append):
        assert (w / LOCK_NAME).read_text() == str(os.getpid())
    assert any("taking over" in m for m in logs) and not (w / LOCK_NAME).exists()


def test_failed_run_leaves_no_empty_work_folder(tmp_path):
    w = tmp_path / "new" / "work"
    with pytest.raises(RuntimeError):
        with work_folder(w, log=lambda m: None):
            (w / "scene").mkdir()
            raise RuntimeError("bad video")
    assert not w.exists()


# ---- resume that resumes ----------------------------------------------------------------

def test_sigint_saves_a_checkpoint_and_the_rerun_continues_identically(small_scene, small_cfg,
                                                                       tmp_path):
    cfg = short(small_cfg, 40, checkpoint_every=0)
    ref = fit(small_scene, cfg, tmp_path / "ref", log=lambda m: None)

    def interrupt(step, row, model):
        if step == 12:
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(FitInterrupted, match="SIGINT at step 13/40; checkpoint saved"):
        fit(small_scene, cfg, tmp_path / "run", log=lambda m: None, on_step=interrupt)
    res = fit(small_scene, cfg, tmp_path / "run", log=lambda m: None)
    assert res.resumed_from == 13
    for (n, p), (_, p2) in zip(ref.model.named_parameters(), res.model.named_parameters()):
        assert torch.allclose(p, p2, atol=1e-6), n


def test_checkpoints_by_time(small_scene, small_cfg, tmp_path, monkeypatch):
    import ompp.training as tr
    clock = iter(range(0, 10_000, 7))   # every step seems to take 7 s
    monkeypatch.setattr(tr.time, "monotonic", lambda: next(clock))
    steps = []
    monkeypatch.setattr(tr, "save_checkpoint", lambda p, step, *a: steps.append(step))
    fit(small_scene, short(small_cfg, 30, checkpoint_every=0, checkpoint_seconds=60), tmp_path,
        log=lambda m: None)
    assert steps[:2] == [9, 18] and steps[-1] == 30


def test_run_control_fields_keep_the_checkpoint(small_cfg):
    a = short(small_cfg, 30)
    b = short(small_cfg, 30, checkpoint_every=7, checkpoint_seconds=5, max_bad_steps=3)
    assert fit_fingerprint(a) == fit_fingerprint(b)
    assert fit_fingerprint(a) != fit_fingerprint(short(small_cfg, 31))


# ---- the fit itself -----------------------------------------------------------------------

def test_non_finite_steps_are_skipped_and_rolled_back(small_scene, small_cfg, monkeypatch):
    import ompp.training as tr
    real = tr.loss_terms
    calls = {"n": 0}

    def flaky(model, batch, cfg, step):
        calls["n"] += 1
        terms = real(model, batch, cfg, step)
        if 12 <= calls["n"] < 18:   # six bad steps in a row: one rollback after five
            terms["total"] = terms["total"] * float("nan")
        return terms
    monkeypatch.setattr(tr, "loss_terms", flaky)
    logs = []
    res = fit(small_scene, short(small_cfg, 30, rollback_every=5), None, log=logs.append)
    assert len(res.history) == 24   # 30 steps, 6 skipped
    assert all(np.isfinite(h.total) for h in res.history)
    assert any("back to the last good state" in m for m in logs)
    assert any("6 step(s) skipped" in m and "1 rollback" in m for m in logs), logs


def test_a_new_prep_field_enters_its_stage_key(small_video, small_cfg, tmp_path):
    """A field added to a stage's config is in that stage's key (and its dependants'),
    with no list of fields to update: changing it remakes that stage, and no other."""
    from data_prep import prepare as sc
    from data_prep.config import MatchConfig, VideoConfig

    @dataclasses.dataclass(frozen=True)
    class NewMatchKnob(MatchConfig):
        new_knob: int = 3

    @dataclasses.dataclass(frozen=True)
    class NewVideoKnob(VideoConfig):
        new_knob: int = 3

    def prepare(**stages):
        logs = []
        prep = dataclasses.replace(small_cfg.prep, **stages)
        sc.prepare_scene(small_video.frames, tmp_path, prep, log=logs.append)
        return {m.split()[1].rstrip(":") for m in logs if m.endswith("cached")}

    def shallow(c):
        return {f.name: getattr(c, f.name) for f in dataclasses.fields(c)}

    m, v = shallow(small_cfg.prep.matches), shallow(small_cfg.prep.video)
    prepare(matches=NewMatchKnob(**m))
    assert prepare(matches=NewMatchKnob(**m)) == {"frames", "flow", "depth", "matches"}
    assert prepare(matches=NewMatchKnob(**m, new_knob=4)) == {"frames", "flow", "depth"}
    # the frames stage is every other stage's input: a new video field remakes them all
    prepare(matches=NewMatchKnob(**m, new_knob=4), video=NewVideoKnob(**v))
    assert prepare(matches=NewMatchKnob(**m, new_knob=4),
                   video=NewVideoKnob(**v, new_knob=4)) == set()


def test_view_finds_its_own_rerun_and_binds_locally(tmp_path, monkeypatch):
    import ompp.cli as cli
    calls = []
    monkeypatch.setattr(cli, "run_viewer", lambda cmd, env: calls.append(cmd) or 0)
    monkeypatch.setenv("PATH", "/nonexistent")   # as with the venv not activated
    monkeypatch.setenv("DISPLAY", ":0")
    rrd = tmp_path / "r.rrd"
    rrd.write_bytes(b"x")
    assert main(["view", str(rrd)]) == 0
    exe = calls[0][0]
    assert os.path.dirname(exe) == os.path.dirname(sys.executable), exe
    assert calls[0][-2:] == ["--bind", "127.0.0.1"]
    assert cli.rerun_executable() == exe
    # several recordings open together, to compare them in the viewer's recording list
    other = tmp_path / "s.rrd"
    other.write_bytes(b"x")
    assert main(["view", str(rrd), str(other)]) == 0
    assert calls[1][1:3] == [str(rrd), str(other)]
    assert main(["view", str(rrd), str(tmp_path / "gone.rrd")]) == 2 and len(calls) == 2


def test_a_killed_recording_is_readable_up_to_its_last_flush(tmp_path):
    code = f"""
import os, numpy as np
from ompp.config import LogConfig
from ompp.records import StepRecord
from ompp.rerun_log import Recorder
rec = Recorder.to_file({str(tmp_path / 'run.rrd')!r}, LogConfig(flush_seconds=0.05))
for step in range(50):
    rec.fit_step(StepRecord(step, {{"total": float(step)}}))
rec.stream.flush()
os._exit(9)   # killed: no close, no footer
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 9, r.stderr
    from ompp.rerun_log import partial_path
    part = partial_path(tmp_path / "run.rrd")
    assert part.exists() and not (tmp_path / "run.rrd").exists()
    from ompp.rerun_log import LOSS, recording_summary
    rows = {k: v["rows"] for k, v in recording_summary(part).items()
            if k.lstrip("/").startswith(LOSS)}
    assert rows and max(rows.values()) == 50, rows


def test_rerun_with_rrd_on_a_finished_fit_replays_its_history(tiny_video, tmp_path, capsys):
    from ompp.rerun_log import LOSS, recording_summary
    q = tmp_path / "q.txt"
    q.write_text("0 10 10\n")
    args = ["track", str(tiny_video), "--queries", str(q), "--out", str(tmp_path / "t.npz"),
            "--preset", "tiny"]
    assert main(args) == 0
    assert main(args) == 0        # no recording: nothing is said to be replayed
    out = capsys.readouterr().out
    assert "resumed from step 60" in out and "replayed" not in out
    assert main(args + ["--rrd", str(tmp_path / "r.rrd")]) == 0
    out = capsys.readouterr().out
    assert "resumed from step 60" in out and "replayed into the recording" in out
    rows = {k: v["rows"] for k, v in recording_summary(tmp_path / "r.rrd").items()
            if k.lstrip("/").startswith(LOSS + "/total")}
    assert list(rows.values()) == [60], rows


def test_disk_full_during_preparation_is_one_line(tiny_video, tmp_path, capsys, monkeypatch):
    import data_prep.correspondences as corr
    q = tmp_path / "q.txt"
    q.write_text("0 10 10\n")

    def full(path, arr, *a, **k):
        raise OSError(28, "No space left on device", str(path))
    monkeypatch.setattr(corr.np, "save", full)
    one_line_error(["track", str(tiny_video), "--queries", str(q), "--out",
                    str(tmp_path / "t.npz"), "--preset", "tiny"], capsys,
                   "No space left on device", rc=1)
    assert not (tmp_path / "t.npz").exists()
