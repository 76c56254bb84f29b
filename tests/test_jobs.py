"""Many videos at once: worker processes and Ray give the serial results, a failed video
is reported while the others finish, and a rerun resumes."""

import numpy as np
import pytest

from data_prep.synthetic import SyntheticSpec, make_video
from ompp.cli import main
from ompp.common.errors import OmppInputError
from ompp.run.jobs import Task, run_tasks


def square(x):
    return x * x


def fail(x):
    raise ValueError(f"bad video {x}")


@pytest.mark.parametrize("jobs", [1, 2])
def test_failed_task_is_reported_and_the_others_finish(jobs):
    tasks = [Task("a", square, (3,)), Task("b", fail, (4,)), Task("c", square, (5,))]
    lines = []
    out = run_tasks(tasks, jobs=jobs, log=lines.append)
    assert [o.name for o in out] == ["a", "b", "c"]
    assert out[0].value == 9 and out[2].value == 25 and out[0].ok and out[2].ok
    assert not out[1].ok and out[1].error.startswith("ValueError: bad video 4")
    assert any("b: FAILED" in ln for ln in lines)


def test_bad_job_settings_are_named():
    with pytest.raises(OmppInputError, match="--jobs"):
        run_tasks([Task("a", square, (1,))], jobs=0)
    with pytest.raises(OmppInputError, match="share a name"):
        run_tasks([Task("a", square, (1,)), Task("a", square, (2,))])


@pytest.fixture(scope="module")
def two_videos(tmp_path_factory):
    d = tmp_path_factory.mktemp("videos")
    for k in range(2):
        make_video(SyntheticSpec(width=64, height=48, n_frames=6, n_tracks=20,
                                 seed=10 + k)).save(d / f"clip{k}")
    return d


def eval_table(args, capfd):
    rc = main(args)
    out = capfd.readouterr().out
    assert rc == 0, out
    return [ln for ln in out.splitlines() if ln.startswith(("clip", "MEAN"))]


def test_eval_in_worker_processes_equals_the_serial_run(two_videos, tmp_path, capfd):
    common = ["eval", str(two_videos), "--preset", "tiny", "--seed", "2", "--threads", "1"]
    serial = eval_table(common + ["--work", str(tmp_path / "s")], capfd)
    parallel = eval_table(common + ["--work", str(tmp_path / "p"), "--jobs", "2"], capfd)
    strip = [ln.rsplit(maxsplit=1)[0] for ln in serial]   # all but the seconds column
    # two clips and the mean, each with ompp, ompp/unrefined and chained-flow
    assert len(serial) == 9 and [ln.rsplit(maxsplit=1)[0] for ln in parallel] == strip
    # a rerun resumes each video from its own work folder
    rc = main(common + ["--work", str(tmp_path / "p"), "--jobs", "2"])
    assert rc == 0 and "resumed" in capfd.readouterr().out


def test_eval_on_a_local_ray_equals_the_serial_run(two_videos, tmp_path, capfd):
    pytest.importorskip("ray", reason="the ray extra is not installed")
    common = ["eval", str(two_videos), "--preset", "tiny", "--seed", "2", "--threads", "1"]
    serial = eval_table(common + ["--work", str(tmp_path / "s")], capfd)
    ray = eval_table(common + ["--work", str(tmp_path / "r"), "--jobs", "2", "--ray", "local"],
                     capfd)
    assert [ln.rsplit(maxsplit=1)[0] for ln in ray] == \
        [ln.rsplit(maxsplit=1)[0] for ln in serial]


def test_track_many_writes_each_video_and_reports_a_failure(two_videos, tmp_path, capfd):
    q = tmp_path / "q.csv"
    q.write_text("t, x, y\n0, 10, 12\n3, 30, 20\n")
    out = tmp_path / "out"
    rc = main(["track-many", str(two_videos / "clip0" / "frames"),
               str(two_videos / "clip1" / "frames"), str(tmp_path / "missing.mp4"),
               "--queries", str(q), "--out", str(out), "--preset", "tiny", "--jobs", "2"])
    text = capfd.readouterr().out
    assert rc == 1   # one video failed ...
    assert "missing: FAILED" in text and "2 of 3 videos tracked" in text
    for name in ("clip0", "clip1"):   # ... the others finished
        z = np.load(out / f"{name}.npz")
        assert z["tracks"].shape == (2, 6, 2) and (out / f"{name}_work").is_dir()
    serial = tmp_path / "serial"
    assert main(["track", str(two_videos / "clip1" / "frames"), "--queries", str(q), "--out",
                 str(serial / "clip1.npz"), "--preset", "tiny"]) == 0
    capfd.readouterr()
    assert np.array_equal(np.load(serial / "clip1.npz")["tracks"],
                          np.load(out / "clip1.npz")["tracks"])


def test_workers_end_when_their_parent_is_killed(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time
    pid_file = tmp_path / "worker.pid"
    code = f"""
from ompp.run.jobs import Task, run_tasks
body = "import os, time; open({str(pid_file)!r}, 'w').write(str(os.getpid())); time.sleep(120)"
run_tasks([Task("a", exec, (body,)), Task("b", exec, (body,))], jobs=2)
"""
    parent = subprocess.Popen([sys.executable, "-c", code])
    try:
        deadline = time.time() + 60
        while not (pid_file.exists() and pid_file.read_text()) and time.time() < deadline:
            time.sleep(0.2)
        worker = int(pid_file.read_text())
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        deadline = time.time() + 15
        while time.time() < deadline:
            try:
                os.kill(worker, 0)
            except ProcessLookupError:
                break
            # a dead child of a dead parent is reaped by init; until then it is a zombie
            if open(f"/proc/{worker}/stat").read().split()[2] == "Z":
                break
            time.sleep(0.2)
        else:
            os.kill(worker, signal.SIGKILL)
            raise AssertionError("the worker outlived its parent by 15 s")
    finally:
        parent.kill()


def test_track_many_takes_a_grid_and_writes_a_recording_per_video(two_videos, tmp_path, capfd):
    out = tmp_path / "out"
    rc = main(["track-many", str(two_videos / "clip0" / "frames"),
               str(two_videos / "clip1" / "frames"), str(tmp_path / "missing.mp4"),
               "--grid", "3", "--grid-frame", "2", "--rrd", "--out", str(out),
               "--preset", "tiny", "--iterations", "10"])
    text = capfd.readouterr().out
    assert rc == 1 and "missing: FAILED" in text and "2 of 3 videos tracked" in text
    for name in ("clip0", "clip1"):
        z = np.load(out / f"{name}.npz")
        assert z["tracks"].shape == (9, 6, 2) and (z["queries"][:, 0] == 2).all()
        assert (out / f"{name}.rrd").stat().st_size > 0


def test_track_many_takes_dense_queries(two_videos, tmp_path, capfd):
    out = tmp_path / "out"
    rc = main(["track-many", str(two_videos / "clip0" / "frames"), "--dense", "0",
               "--dense-stride", "8", "--out", str(out), "--preset", "tiny",
               "--iterations", "10"])
    assert rc == 0, capfd.readouterr().err
    z = np.load(out / "clip0.npz")
    rows, cols = z["grid_shape"]
    assert z["tracks"].shape[0] == rows * cols > 1


def test_a_worker_killed_with_kill_9_costs_only_its_video(tmp_path):
    """track-many --jobs 2 over four videos: one worker is killed with kill -9 mid-fit and
    one video's frames are damaged. The other two finish, the two failures are reported
    in one line each; a rerun finishes the killed one from its checkpoint; the outputs
    equal the serial run's (``benchmarks/hostile/load_cases.py`` does the same with 20 videos)."""
    import os
    import signal
    import subprocess
    import sys
    import time
    videos = []
    for k in range(4):
        d = make_video(SyntheticSpec(width=64, height=48, n_frames=5, n_tracks=10,
                                     seed=20 + k)).save(tmp_path / "in" / f"v{k}")
        videos.append(d / "frames")
    damaged = videos[2] / "00002.png"
    damaged.write_bytes(damaged.read_bytes()[:50])
    q = tmp_path / "q.txt"
    q.write_text("0 10 10\n2 30 20\n")
    common = ["--queries", str(q), "--preset", "tiny", "--seed", "3", "--set",
              "train.iterations=80", "--set", "train.checkpoint_every=10"]
    cmd = [sys.executable, "-c", "import sys; from ompp.cli import main; "
           "sys.exit(main(sys.argv[1:]))"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    out = tmp_path / "out"
    run = subprocess.Popen(cmd + ["track-many", *map(str, videos), "--out", str(out),
                                  "--jobs", "2", *common], env=env, text=True,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    victim = out / "v1_work"
    deadline = time.time() + 300
    while time.time() < deadline and not list((victim / "fit").glob("checkpoint*.pt")):
        time.sleep(0.1)
    worker = int((victim / ".ompp.lock").read_text())   # the lock holds its run's pid
    os.kill(worker, signal.SIGKILL)
    text, _ = run.communicate(timeout=600)
    assert run.returncode == 1 and "Traceback" not in text, text
    assert "v1: FAILED: worker process died (killed by signal 9)" in text, text
    assert "v2: FAILED: OmppInputError: frame" in text and "truncated" in text, text
    assert "2 of 4 videos tracked" in text, text
    damaged.unlink()   # the user fixes the damaged video (drops the cut frame)
    again = subprocess.run(cmd + ["track-many", *map(str, videos), "--out", str(out),
                                  "--jobs", "2", *common], env=env, text=True,
                           capture_output=True, timeout=600)
    assert again.returncode == 0, again.stdout + again.stderr
    assert "[v1] [fit] resumed from step" in again.stdout, again.stdout
    for k in (1,):   # the killed one, resumed: as if it had never been stopped
        serial = tmp_path / "serial" / f"v{k}.npz"
        assert subprocess.run(cmd + ["track", str(videos[k]), "--out", str(serial), *common],
                              env=env, capture_output=True).returncode == 0
        assert np.array_equal(np.load(serial)["tracks"], np.load(out / f"v{k}.npz")["tracks"])


def test_ten_runs_at_once_on_ten_work_folders(tmp_path):
    import os
    import subprocess
    import sys
    v = make_video(SyntheticSpec(width=64, height=48, n_frames=5, n_tracks=10, seed=5))
    frames = v.save(tmp_path / "v") / "frames"
    q = tmp_path / "q.txt"
    q.write_text("0 10 10\n")
    cmd = [sys.executable, "-c", "import sys; from ompp.cli import main; "
           "sys.exit(main(sys.argv[1:]))", "track", str(frames), "--queries", str(q),
           "--preset", "tiny", "--set", "train.iterations=5"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    procs = [subprocess.Popen(cmd + ["--out", str(tmp_path / f"t{i}.npz"), "--work",
                                     str(tmp_path / f"w{i}")], env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for i in range(10)]
    results = [p.communicate(timeout=900) for p in procs]
    assert all(p.returncode == 0 for p in procs), [e for _, e in results]
    first = np.load(tmp_path / "t0.npz")["tracks"]
    for i in range(10):   # same seed, one thread each: the same tracks in every process
        assert np.array_equal(np.load(tmp_path / f"t{i}.npz")["tracks"], first)
        assert not [p for p in (tmp_path / f"w{i}").rglob("*") if ".tmp" in p.name]
