"""Nothing silently wrong, nothing lost, no traceback (issue 12): each case one test."""

import dataclasses
import os
import shutil
import signal
import subprocess
import sys

import cv2
import numpy as np
import pytest
import torch

from ompp.common.options import RunOptions
from data_prep.synthetic import SyntheticSpec, make_video
from data_prep.video import list_frames, read_video
from ompp.cli import main
from ompp.common.errors import FitError, FitInterrupted, OmppInputError
from ompp.common.outputs import atomic_output, check_output
from ompp.fit.checkpoint import previous_path
from ompp.fit.resume import fit_fingerprint
from ompp.fit.strategies import FitStrategy
from ompp.fit.training import fit
from ompp.run.workdir import LOCK_NAME, work_folder
from ompp.tracking.queries import load_queries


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
        res = fit(small_scene, cfg, d, RunOptions(log=logs.append))
        assert res.resumed_from == 0 and len(res.history) == 20
        assert any("does not load" in m for m in logs), logs
        assert any(p.name.startswith("checkpoint.pt.broken-") for p in d.iterdir())


def test_truncated_checkpoint_falls_back_to_the_previous_one(small_scene, small_cfg, tmp_path):
    cfg = short(small_cfg, 40)
    fit(small_scene, short(small_cfg, 40), tmp_path, RunOptions(log=lambda m: None))
    ck = tmp_path / "checkpoint.pt"
    assert previous_path(ck).exists()   # the checkpoint of step 20
    data = ck.read_bytes()
    ck.write_bytes(data[: len(data) // 2])
    logs = []
    res = fit(small_scene, cfg, tmp_path, RunOptions(log=logs.append))
    assert res.resumed_from == 20 and any("previous checkpoint" in m for m in logs), logs


def can_mount_tmpfs() -> bool:
    return shutil.which("unshare") is not None and subprocess.run(
        ["unshare", "-rm", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt"],
        capture_output=True).returncode == 0


needs_tmpfs = pytest.mark.skipif(not can_mount_tmpfs(), reason="a real full file system "
                                 "needs a small tmpfs, mounted in a user namespace "
                                 "(unshare -rm), which this machine does not allow")


def in_full_filesystem(tmp_path, size: str, script: str) -> subprocess.CompletedProcess:
    """Run the shell ``script`` with a tmpfs of ``size`` mounted at ``tmp_path/small`` (in
    a mount namespace of its own, so nothing outlives it); ``$OMPP`` runs the CLI."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    ompp = tmp_path / "ompp.sh"
    ompp.write_text(f"#!/bin/sh\nexec {sys.executable} -c 'import sys; from ompp.cli import "
                    "main; sys.exit(main(sys.argv[1:]))' \"$@\"\n")
    ompp.chmod(0o755)
    env = dict(os.environ, OMPP=str(ompp), M=str(mnt), OMP_NUM_THREADS="1")
    return subprocess.run(["unshare", "-rm", "sh", "-c",
                           f"mount -t tmpfs -o size={size} tmpfs $M && {script}"],
                          capture_output=True, text=True, env=env, timeout=600)


@needs_tmpfs
def test_disk_full_at_a_checkpoint_keeps_the_fit(tiny_video, tmp_path):
    """A real full disk: torch.save then raises RuntimeError from its zip writer, not
    OSError (the patched test of issue 12 simulated the wrong failure)."""
    q = tmp_path / "q.txt"
    q.write_text("0 10 10\n")
    args = f"track {tiny_video} --queries {q} --work $M/w --preset tiny"
    p = in_full_filesystem(tmp_path, "16m", (
        f"$OMPP {args} --out {tmp_path}/a.npz --set train.iterations=10 >/dev/null 2>&1; "
        "dd if=/dev/zero of=$M/filler bs=4k 2>/dev/null; "
        f"$OMPP {args} --out {tmp_path}/b.npz --set train.iterations=30 "
        "--set train.checkpoint_every=10; echo rc=$?; ls -a $M/w/fit"))
    out = p.stdout + p.stderr
    assert "rc=0" in p.stdout and "Traceback" not in out, out
    assert "not written (No space left on device" in out, out
    assert (tmp_path / "b.npz").exists()
    assert ".tmp" not in p.stdout.split("rc=0")[1], out   # no temporary checkpoint left


@needs_tmpfs
def test_disk_full_during_preparation_is_one_line(tiny_video, tmp_path):
    q = tmp_path / "q.txt"
    q.write_text("0 10 10\n")
    p = in_full_filesystem(tmp_path, "96k", (
        f"$OMPP track {tiny_video} --queries {q} --out {tmp_path}/t.npz --work $M/w "
        "--preset tiny --set train.iterations=10; echo rc=$?; "
        "find $M/w -name '*tmp*' | wc -l"))
    err = p.stderr.strip().splitlines()
    assert "rc=1" in p.stdout and len(err) == 1 and "Traceback" not in p.stderr, p.stderr
    assert "No space left on device" in err[0] and "free the space" in err[0], err
    assert p.stdout.strip().splitlines()[-1] == "0", p.stdout   # no temporary file left
    assert not (tmp_path / "t.npz").exists()


def hold_work_folder(w):
    """A process holding work folder ``w`` as a run does, until killed."""
    p = subprocess.Popen([sys.executable, "-c",
                          "import sys, time; from ompp.run.workdir import work_folder\n"
                          f"with work_folder({str(w)!r}, log=lambda m: None):\n"
                          "    print('held', flush=True); time.sleep(60)"],
                         stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "held"
    return p


def test_work_folder_lock(tmp_path):
    w = tmp_path / "work"
    holder = hold_work_folder(w)
    try:
        with pytest.raises(OmppInputError, match=f"in use by process {holder.pid}") as e:
            with work_folder(w, log=lambda m: None):
                pass
        assert str(w / LOCK_NAME) in str(e.value)   # the message names the lock file
    finally:
        holder.kill()   # kill -9: the kernel releases its lock, its file stays behind
        holder.wait()
    assert (w / LOCK_NAME).read_text() == str(holder.pid)
    logs = []
    with work_folder(w, log=logs.append):
        assert (w / LOCK_NAME).read_text() == str(os.getpid())
    assert any("taking over" in m for m in logs) and not (w / LOCK_NAME).exists()


def test_a_lock_file_of_an_unrelated_live_process_is_taken_over(tmp_path):
    """A pid in a lock file means nothing once its run ended: the pid may belong to any
    process now (here 1, which is always alive)."""
    w = tmp_path / "work"
    w.mkdir()
    (w / LOCK_NAME).write_text("1")
    logs = []
    with work_folder(w, log=logs.append):
        pass
    assert any("taking over the lock of an ended run (pid 1)" in m for m in logs), logs


def test_two_runs_on_one_work_folder_one_is_refused(tiny_video, tmp_path):
    q = tmp_path / "q.txt"
    q.write_text("0 10 10\n")
    cmd = [sys.executable, "-c", "import sys; from ompp.cli import main; "
           "sys.exit(main(sys.argv[1:]))", "track", str(tiny_video), "--queries", str(q),
           "--work", str(tmp_path / "w"), "--preset", "tiny", "--set", "train.iterations=40"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    procs = [subprocess.Popen(cmd + ["--out", str(tmp_path / f"t{i}.npz")], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    rcs = sorted(p.returncode for p in procs)
    errs = "".join(e for _, e in outs)
    assert "Traceback" not in errs, errs
    # one fits; the other is refused at once, or (when it came second) finds the fit made
    assert rcs in ([0, 2], [0, 0]), (rcs, errs)
    if rcs == [0, 2]:
        assert "in use by process" in errs and LOCK_NAME in errs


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
    ref = fit(small_scene, cfg, tmp_path / "ref", RunOptions(log=lambda m: None))

    def interrupt(step, row, model):
        if step == 12:
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(FitInterrupted, match="SIGINT at step 13/40; checkpoint saved"):
        fit(small_scene, cfg, tmp_path / "run", RunOptions(log=lambda m: None, on_step=interrupt))
    res = fit(small_scene, cfg, tmp_path / "run", RunOptions(log=lambda m: None))
    assert res.resumed_from == 13
    for (n, p), (_, p2) in zip(ref.model.named_parameters(), res.model.named_parameters()):
        assert torch.allclose(p, p2, atol=1e-6), n


def test_checkpoints_by_time(small_scene, small_cfg, tmp_path, monkeypatch):
    import ompp.fit.checkpoint as tr
    clock = iter(range(0, 10_000, 7))   # every step seems to take 7 s
    monkeypatch.setattr(tr.time, "monotonic", lambda: next(clock))
    steps = []
    monkeypatch.setattr(tr, "save_checkpoint", lambda p, step, *a: steps.append(step))
    fit(small_scene, short(small_cfg, 30, checkpoint_every=0, checkpoint_seconds=60), tmp_path,
        RunOptions(log=lambda m: None))
    assert steps[:2] == [9, 18] and steps[-1] == 30


def test_run_control_fields_keep_the_checkpoint(small_cfg):
    a = short(small_cfg, 30)
    b = short(small_cfg, 30, checkpoint_every=7, checkpoint_seconds=5, max_bad_steps=3)
    assert fit_fingerprint(a) == fit_fingerprint(b)
    assert fit_fingerprint(a) != fit_fingerprint(short(small_cfg, 31))


# ---- the fit itself -----------------------------------------------------------------------

class NaNLoss(FitStrategy):
    """A fault through the fit's public hook: the n-th call's weights (counted from 1, every
    step tried) are NaN where ``bad(n)``, so that step's loss is not finite."""

    def __init__(self, bad):
        self.bad, self.calls = bad, 0

    def reweight(self, err, batch, valid, step, weights):
        self.calls += 1
        return weights * float("nan") if self.bad(self.calls) else weights


def test_non_finite_steps_are_skipped_and_rolled_back(small_scene, small_cfg):
    # six bad steps in a row (the 12th to the 17th): one rollback after five
    flaky = NaNLoss(lambda n: 12 <= n < 18)
    logs = []
    res = fit(small_scene, short(small_cfg, 30, rollback_every=5), None,
              RunOptions(log=logs.append, strategies=(flaky,)))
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
    import ompp.cli.view as cli
    calls = []
    monkeypatch.setattr(cli, "run_viewer", lambda cmd, env: calls.append(cmd) or 0)
    monkeypatch.setenv("PATH", "/nonexistent")   # as with the venv not activated
    monkeypatch.setenv("DISPLAY", ":0")
    rrd = tmp_path / "r.rrd"
    rrd.write_bytes(b"RRF2 a recording")
    assert main(["view", str(rrd)]) == 0
    exe = calls[0][0]
    assert os.path.dirname(exe) == os.path.dirname(sys.executable), exe
    assert calls[0][-2:] == ["--bind", "127.0.0.1"]
    assert cli.rerun_executable() == exe
    # several recordings open together, to compare them in the viewer's recording list
    other = tmp_path / "s.rrd"
    other.write_bytes(b"RRF2 a recording")
    assert main(["view", str(rrd), str(other)]) == 0
    assert calls[1][1:3] == [str(rrd), str(other)]
    assert main(["view", str(rrd), str(tmp_path / "gone.rrd")]) == 2 and len(calls) == 2


def test_a_killed_recording_is_readable_up_to_its_last_flush(tmp_path):
    code = f"""
import os, numpy as np
from ompp.config import LogConfig
from ompp.fit.records import StepRecord
from ompp.viz.recording import Recorder
rec = Recorder.to_file({str(tmp_path / 'run.rrd')!r}, LogConfig(flush_seconds=0.05))
for step in range(50):
    rec.fit_step(StepRecord(step, {{"total": float(step)}}))
rec.stream.flush()
os._exit(9)   # killed: no close, no footer
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 9, r.stderr
    from ompp.viz.recording import partial_path
    part = partial_path(tmp_path / "run.rrd")
    assert part.exists() and not (tmp_path / "run.rrd").exists()
    from ompp.viz.recording import LOSS, recording_summary
    rows = {k: v["rows"] for k, v in recording_summary(part).items()
            if k.lstrip("/").startswith(LOSS)}
    assert rows and max(rows.values()) == 50, rows


def test_rerun_with_rrd_on_a_finished_fit_replays_its_history(tiny_video, tmp_path, capsys):
    from ompp.viz.recording import LOSS, recording_summary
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


# ---- issue 22: nothing overwritten, nothing discarded without a word ------------------------

def test_no_output_replaces_an_input(tmp_path, capsys):
    from data_prep.video import write_video
    v = tmp_path / "in.mp4"
    write_video(v, make_video(SyntheticSpec(width=64, height=48, n_frames=5, seed=4)).frames)
    before = v.read_bytes()
    q = tmp_path / "q.txt"
    q.write_text("0 10 10\n")
    one_line_error(["track", str(v), "--queries", str(q), "--out", str(tmp_path / "t.npz"),
                    "--overlay", str(v), "--preset", "tiny"], capsys, "is the input video")
    assert v.read_bytes() == before and not (tmp_path / "t_work").exists()
    np.savez(tmp_path / "s.npz", tracks=np.zeros((1, 5, 2), np.float32),
             occluded=np.zeros((1, 5), bool), queries=np.zeros((1, 3)))
    link = tmp_path / "link.npz"
    link.symlink_to(tmp_path / "s.npz")   # another spelling of the same file
    one_line_error(["track", str(v), "--queries", str(q), "--out", str(link), "--supervise",
                    str(tmp_path / "s.npz"), "--preset", "tiny"], capsys,
                   "is the --supervise tracks")


def test_track_many_refuses_two_inputs_of_one_name(tiny_video, tmp_path, capsys):
    other = tmp_path / "b" / "folder"
    shutil.copytree(tiny_video.parent, other)
    q = tmp_path / "q.txt"
    q.write_text("0 10 10\n")
    one_line_error(["track-many", str(tiny_video), str(other / "frames"), "--queries", str(q),
                    "--out", str(tmp_path / "o"), "--preset", "tiny"], capsys,
                   "share a name")  # before any work


def test_a_fit_made_with_other_settings_is_kept_and_resumed(small_scene, small_cfg, tmp_path):
    logs = []
    a, b = short(small_cfg, 30), short(small_cfg, 20)
    first = fit(small_scene, a, tmp_path, RunOptions(log=logs.append))
    fit(small_scene, b, tmp_path, RunOptions(log=logs.append))
    assert any("was made with other settings: kept in kept/" in m for m in logs), logs
    logs.clear()
    again = fit(small_scene, a, tmp_path, RunOptions(log=logs.append))
    assert again.resumed_from == 30 and any("resuming it" in m for m in logs), logs
    for k, v in first.model.state_dict().items():
        assert torch.equal(v, again.model.state_dict()[k])
    # the 20-step fit is the one kept now, and no more than KEEP_FITS are kept
    from ompp.fit.checkpoint import KEEP_FITS, KEPT
    for it in range(21, 21 + KEEP_FITS + 1):
        fit(small_scene, short(small_cfg, it), tmp_path, RunOptions(log=logs.append))
    assert len(list((tmp_path / KEPT).iterdir())) == KEEP_FITS
    assert any("deleted the oldest kept fit" in m for m in logs)


def test_another_video_in_the_same_folder_keeps_the_first_scene(small_cfg, tmp_path):
    from data_prep.prepare import KEPT_SCENES, prepare_scene
    va = make_video(SyntheticSpec(width=64, height=48, n_frames=5, seed=1)).frames
    vb = make_video(SyntheticSpec(width=64, height=48, n_frames=6, seed=2)).frames
    logs = []
    prepare_scene(va, tmp_path / "scene", small_cfg.prep, log=logs.append)
    prepare_scene(vb, tmp_path / "scene", small_cfg.prep, log=logs.append)
    assert any(f"kept in {KEPT_SCENES}/" in m for m in logs), logs
    logs.clear()
    s = prepare_scene(va, tmp_path / "scene", small_cfg.prep, log=logs.append)
    assert s.n_frames == 5 and any("using it" in m for m in logs)
    assert all("cached" in m for m in logs if m.startswith("[prep] ") and ":" in m
               and "kept" not in m), logs


# ---- issue 22: silently wrong ---------------------------------------------------------------

@pytest.mark.parametrize("text, expected", [
    ("x,y,t\n10,20,1\n30,12,3\n", [[1, 10, 20], [3, 30, 12]]),
    ("t, x, y\n1 10 20\n", [[1, 10, 20]]),
    ("Frame;X;Y\n".replace(";", ","), None),          # no rows: refused below
    ("y x frame\n20 10 1\n", [[1, 10, 20]]),
])
def test_csv_headers_name_the_columns(tmp_path, text, expected):
    p = tmp_path / "q.csv"
    p.write_text(text)
    if expected is None:
        with pytest.raises(OmppInputError, match="shape"):
            load_queries(p)
    else:
        assert load_queries(p).tolist() == expected


@pytest.mark.parametrize("header", ["frame,u,v", "t,x,x", "a b c"])
def test_csv_headers_with_unknown_names_are_refused(tmp_path, header):
    p = tmp_path / "q.csv"
    p.write_text(f"{header}\n1,10,20\n")
    with pytest.raises(OmppInputError, match="expected the columns t"):
        load_queries(p)


def test_a_video_file_cut_short_is_refused(tmp_path):
    frames = make_video(SyntheticSpec(width=64, height=48, n_frames=40, seed=4)).frames
    p = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"MJPG"), 24, (64, 48))
    for f in frames:
        w.write(np.ascontiguousarray(f[..., ::-1]))
    w.release()
    assert len(read_video(p)) == 40
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(OmppInputError, match="container says 40 frames, but only"):
        read_video(p)


def annotated(tmp_path, width, height, name="clip"):
    v = make_video(SyntheticSpec(width=64, height=48, n_frames=6, n_tracks=10, seed=4))
    d = tmp_path / "ds" / name
    v.save(d)
    np.savez(d / "annotations.npz", points=v.points, occluded=v.occluded, width=width,
             height=height)
    return tmp_path / "ds"


def test_eval_checks_the_annotations_size_against_the_frames(tmp_path, capsys):
    ds = annotated(tmp_path, 854, 480)
    one_line_error(["eval", str(ds), "--work", str(tmp_path / "w"), "--preset", "tiny"],
                   capsys, "say the frames are 854x480, but the frames in")


def test_eval_refuses_a_misspelled_video_name(tmp_path, capsys):
    ds = annotated(tmp_path, 64, 48)
    annotated(tmp_path, 64, 48, "other")
    one_line_error(["eval", str(ds), "--work", str(tmp_path / "w"), "--preset", "tiny",
                    "--videos", "clip,otehr"], capsys, "'otehr' not in")


def test_the_bad_step_count_survives_rollbacks(small_scene, small_cfg):
    """A fault that comes back a step after each rollback must end the fit: the count of
    bad steps restarts only after ``rollback_every`` good steps."""
    flaky = NaNLoss(lambda n: n > 10 and n % 6)   # five bad steps, one good, again and again
    logs = []
    with pytest.raises(FitError, match="not finite at 20 steps"):
        fit(small_scene, short(small_cfg, 200, rollback_every=10), None,
            RunOptions(log=logs.append, strategies=(flaky,)))
    assert sum("back to the last good state" in m for m in logs) == 3


# ---- issue 22: tracebacks and late errors ---------------------------------------------------

def test_frames_too_small_for_the_flow_are_refused_before_any_work(tmp_path, capsys):
    (tmp_path / "v" / "frames").mkdir(parents=True)
    for t in range(5):
        cv2.imwrite(str(tmp_path / "v" / "frames" / f"{t:05d}.png"),
                    np.random.default_rng(t).integers(0, 255, (10, 10, 3), np.uint8))
    q = tmp_path / "q.txt"
    q.write_text("0 5 5\n")
    one_line_error(["track", str(tmp_path / "v" / "frames"), "--queries", str(q), "--out",
                    str(tmp_path / "t.npz"), "--preset", "tiny"], capsys,
                   "DIS flow needs at least 12 px")
    assert not (tmp_path / "t_work").exists()


@pytest.mark.parametrize("damage", ["stages.json", "meta.json", "pool", "depth.npy",
                                    "matches.npz"])
def test_a_damaged_scene_file_remakes_its_stage_with_a_warning(small_video, small_cfg,
                                                               tmp_path, damage):
    from data_prep.prepare import prepare_scene
    root = tmp_path / "scene"
    prepare_scene(small_video.frames, root, small_cfg.prep, log=lambda m: None)
    pool = sorted((root / "pools").glob("*.npy"))[3]
    target = {"pool": pool}.get(damage, root / damage)
    good = target.read_bytes()
    target.write_bytes(good[: len(good) // 3])
    logs = []
    scene = prepare_scene(small_video.frames, root, small_cfg.prep, log=logs.append)
    warned = [m for m in logs if "warning" in m]
    assert len(warned) == 1 and target.name in warned[0], logs
    assert target.read_bytes() == good or damage in ("stages.json", "meta.json")
    assert scene.n_frames == small_video.frames.shape[0] and len(scene.flow_pairs()) > 0
    scene.matches()


def test_scene_json_files_are_written_whole(small_video, small_cfg, tmp_path):
    from data_prep.prepare import prepare_scene
    root = tmp_path / "scene"
    prepare_scene(small_video.frames, root, small_cfg.prep, log=lambda m: None)
    assert not [p for p in root.rglob("*") if ".tmp" in p.name]


def test_a_legal_long_out_name_works_and_a_too_long_one_fails_first(tiny_video, tmp_path,
                                                                    capsys):
    q = tmp_path / "q.txt"
    q.write_text("0 10 10\n")
    long = tmp_path / ("t" * 251 + ".npz")   # 255 bytes: the most a name may have
    assert main(["track", str(tiny_video), "--queries", str(q), "--out", str(long),
                 "--work", str(tmp_path / "w"), "--preset", "tiny", "--set",
                 "train.iterations=10"]) == 0
    assert long.exists()
    capsys.readouterr()
    one_line_error(["track", str(tiny_video), "--queries", str(q), "--out",
                    str(tmp_path / ("t" * 300 + ".npz")), "--work", str(tmp_path / "w2"),
                    "--preset", "tiny"], capsys, "this file system allows 255")
    assert not (tmp_path / "w2").exists()


def test_os_errors_get_the_advice_of_their_cause(tmp_path):
    from ompp.cli import os_error_advice
    (tmp_path / "f").write_text("x")
    with pytest.raises(OSError) as e:
        (tmp_path / "f" / "sub").mkdir()       # a file where a folder belongs
    assert "free the space" not in os_error_advice(e.value)
    assert "a file where a folder belongs" in os_error_advice(e.value)
    with pytest.raises(OSError) as e:
        open("/dev/full", "w").write("x" * 100_000)
    assert "free the space" in os_error_advice(e.value)


@pytest.mark.parametrize("command", [["demo", "--out", "{f}"], ["demo", "--out", "{f}/sub"],
                                     ["data", "tapvid-davis", "--to", "{f}", "--from", "{f}"],
                                     ["track-many", "{v}", "--queries", "{q}", "--out", "{f}"]])
def test_output_folders_that_are_files_fail_first(tiny_video, tmp_path, capsys, command):
    f = tmp_path / "afile"
    f.write_text("x")
    q = tmp_path / "q.txt"
    q.write_text("0 10 10\n")
    args = [a.format(f=f, v=tiny_video, q=q) for a in command] + (
        ["--preset", "tiny"] if command[0] != "data" else [])
    one_line_error(args, capsys, "file")
    assert f.read_text() == "x"
