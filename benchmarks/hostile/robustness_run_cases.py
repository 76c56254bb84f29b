"""The hand-written hostile cases of a run, registered with ``robustness_kit.case``
when imported (``robustness_cases.py`` runs them): data lost, silently wrong
results, tracebacks and late errors, misleading messages."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))   # the repository: benchmarks.*
from benchmarks.hostile.robustness_kit import (  # noqa: E402
    SHELL_OMPP, TINY, Env, Run, annotated_dataset, case, frames_folder, queries, refused,
    video_file)


# ---- data lost ---------------------------------------------------------------------------

@case("--overlay names the input video", "data lost")
def _(e: Env, d: Path):
    v = video_file(d / "in.mp4", four="mp4v")
    before = v.read_bytes()
    r = e.ompp("track", v, "--queries", queries(d / "q.txt"), "--out", d / "t.npz",
               "--overlay", v, *TINY)
    if v.read_bytes() != before:
        return "data lost", f"exit {r.rc}: the input video was overwritten"
    return refused(r, "input")


@case("--out names the --supervise tracks", "data lost")
def _(e: Env, d: Path):
    v = video_file(d / "in.avi")
    r0 = e.ompp("track", v, "--queries", queries(d / "q.txt"), "--out", d / "t.npz", *TINY)
    assert r0.rc == 0, r0.err
    before = (d / "t.npz").read_bytes()
    r = e.ompp("track", v, "--queries", d / "q.txt", "--out", d / "t.npz", "--supervise",
               d / "t.npz", "--work", d / "w2", *TINY)
    if (d / "t.npz").read_bytes() != before:
        return "data lost", f"exit {r.rc}: the supervision tracks were overwritten"
    return refused(r, "input")


@case("a setting changed and back: the first fit is kept", "data lost")
def _(e: Env, d: Path):
    v = video_file(d / "in.avi")
    q = queries(d / "q.txt")
    args = ["track", v, "--queries", q, "--out", d / "t.npz", "--work", d / "w",
            "--preset", "tiny"]
    e.ompp(*args, "--set", "train.iterations=60")
    e.ompp(*args, "--set", "train.iterations=20")
    r = e.ompp(*args, "--set", "train.iterations=60")
    if "resumed from step 60" in r.out + r.err:
        return "ok", "the 60-step fit was kept: " + next(
            ln for ln in (r.out + r.err).splitlines() if "kept" in ln or "resum" in ln)[:120]
    return "data lost", "the 60-step fit was made again"


@case("another video in the same --work: the first scene is kept", "data lost")
def _(e: Env, d: Path):
    a, b = video_file(d / "a.avi"), frames_folder(d / "b")
    q = queries(d / "q.txt")
    common = ["--queries", q, "--work", d / "w", *TINY]
    e.ompp("track", a, "--out", d / "a.npz", *common)
    e.ompp("track", b, "--out", d / "b.npz", *common)
    r = e.ompp("track", a, "--out", d / "a.npz", *common)
    text = r.out + r.err
    if "[prep] frames: cached" in text and "resumed from step 30" in text:
        return "ok", "scene and fit of the first video kept and reused"
    return "data lost", "the first video was prepared and fitted again"


def _unshare_ok() -> bool:
    return shutil.which("unshare") is not None and subprocess.run(
        ["unshare", "-rm", "true"], capture_output=True).returncode == 0


def in_small_tmpfs(e: Env, d: Path, size: str, script) -> subprocess.CompletedProcess:
    """Run ``script(video, queries, mount)`` (shell text) with a tmpfs of ``size`` mounted at
    ``d/small``, in a mount namespace of its own."""
    v = video_file(d / "in.avi")
    q = queries(d / "q.txt")
    mnt = d / "small"
    mnt.mkdir()
    env = dict(os.environ, PYTHONPATH=str(e.code), OMP_NUM_THREADS="1")
    return subprocess.run(["unshare", "-rm", "sh", "-c", f"mount -t tmpfs -o size={size} "
                           f"tmpfs {mnt} && " + script(v, q, mnt)],
                          capture_output=True, text=True, env=env, timeout=600)


@case("disk full at a checkpoint (real tmpfs)", "data lost")
def _(e: Env, d: Path):
    if not _unshare_ok():
        return "skipped", "no user namespaces here"
    # prepare and fit once with room, then fill the disk and fit with other settings
    p = in_small_tmpfs(e, d, "24m", lambda v, q, mnt: (
        f"{SHELL_OMPP} track {v} --queries {q} --out {d}/a.npz --work {mnt}/w "
        f"{' '.join(TINY)} > {d}/1.log 2>&1; "
        f"dd if=/dev/zero of={mnt}/filler bs=4k 2>/dev/null; "
        f"{SHELL_OMPP} track {v} --queries {q} --out {d}/b.npz --work {mnt}/w "
        f"{' '.join(TINY)} --seed 7 --set train.checkpoint_every=10; echo rc=$?"))
    r = Run(0 if "rc=0" in p.stdout else 1, p.stdout, p.stderr, 0)
    if "Traceback" in p.stderr:
        return "traceback", r.last()
    if (d / "b.npz").exists() and "not written" in p.stdout + p.stderr:
        return "ok", "fit finished, tracks written; " + next(
            ln for ln in (p.stdout + p.stderr).splitlines() if "not written" in ln)[:110]
    return "data lost", r.last()


@case("disk full while preparing (real tmpfs)", "data lost")
def _(e: Env, d: Path):
    if not _unshare_ok():
        return "skipped", "no user namespaces here"
    p = in_small_tmpfs(e, d, "256k", lambda v, q, mnt: (
        f"{SHELL_OMPP} track {v} --queries {q} --out {d}/a.npz --work {mnt}/w "
        f"{' '.join(TINY)}; echo rc=$?; ls -a {mnt}/w/scene 2>/dev/null | grep -c tmp"))
    r = Run(1, p.stdout, p.stderr, 0)
    if "Traceback" in p.stderr:
        return "traceback", r.last()
    tmp_left = p.stdout.strip().splitlines()[-1] not in ("0", "") if p.stdout.strip() else False
    if r.one_line_error and "No space left" in p.stderr and "free the space" in p.stderr:
        return ("refused" if not tmp_left else "misleading"), r.last() + (
            " (temporary files left)" if tmp_left else "")
    return "misleading", r.last()


# ---- silently wrong ----------------------------------------------------------------------

def _set_case(name: str, setting: str):
    @case(f"--set {setting}", "silently wrong")
    def _(e: Env, d: Path):
        v = video_file(d / "in.avi")
        r = e.ompp("track", v, "--queries", queries(d / "q.txt"), "--out", d / "t.npz",
                   "--preset", "tiny", "--set", "train.iterations=30", "--set", setting)
        return refused(r, setting.split("=")[0])


for s in ("train.iterations=0", "train.lr_deform=-0.01", "train.lr_deform=1000",
          "train.pairs_per_batch=0", "prep.video.max_side=0", "inference.cycle_median_frames=2",
          "loss.w_depth=-1", "train.seed=-5", "prep.flow.cycle_threshold_px=nan"):
    _set_case(s, s)


@case("Python API: TrainConfig(iterations=0)", "silently wrong")
def _(e: Env, d: Path):
    r = e.python("from ompp.config import TrainConfig\n"
                 "try:\n    TrainConfig(iterations=0)\nexcept ValueError as x:\n"
                 "    print('refused:', x)\nelse:\n    print('accepted')")
    return ("refused", r.out.strip()[:150]) if r.out.startswith("refused") else (
        "silently wrong", "accepted")


@case("CSV header x,y,t read by name", "silently wrong")
def _(e: Env, d: Path):
    v = video_file(d / "in.avi")
    q = queries(d / "q.csv", "x,y,t\n10,20,1\n30,12,3\n")
    r = e.ompp("track", v, "--queries", q, "--out", d / "t.npz", *TINY)
    if r.rc != 0:
        return ("traceback" if r.traceback else "misleading"), "columns misread: " + r.last()
    got = np.load(d / "t.npz")["queries"]
    if np.allclose(got, [[1, 10, 20], [3, 30, 12]]):
        return "ok", "queries read as (t, x, y) = (1, 10, 20), (3, 30, 12)"
    return "silently wrong", f"queries taken as {got.tolist()}"


@case("CSV header with an unknown column", "silently wrong")
def _(e: Env, d: Path):
    v = video_file(d / "in.avi")
    q = queries(d / "q.csv", "frame,u,v\n1,10,20\n")
    return refused(e.ompp("track", v, "--queries", q, "--out", d / "t.npz", *TINY), "header")


@case("video file cut short (AVI, half its bytes)", "silently wrong")
def _(e: Env, d: Path):
    v = video_file(d / "in.avi", n=40)
    data = v.read_bytes()
    v.write_bytes(data[: len(data) // 2])
    return refused(e.ompp("track", v, "--queries", queries(d / "q.txt"), "--out",
                          d / "t.npz", *TINY), "decode")


@case("eval: annotations say 854x480, frames are 64x48", "silently wrong")
def _(e: Env, d: Path):
    ds = annotated_dataset(d, 854, 480)
    return refused(e.ompp("eval", ds, "--work", d / "w", "--no-baseline", *TINY), "854x480")


@case("eval --videos with a misspelled name", "silently wrong")
def _(e: Env, d: Path):
    ds = annotated_dataset(d)
    annotated_dataset(d, name="other")
    return refused(e.ompp("eval", ds, "--work", d / "w", "--videos", "clip,otehr",
                          "--no-baseline", *TINY), "otehr")


# ---- tracebacks and late errors ----------------------------------------------------------

@case("frames of 10x10 pixels (under DIS's 12)", "traceback")
def _(e: Env, d: Path):
    v = frames_folder(d / "f", w=10, h=10)
    return refused(e.ompp("track", v, "--queries", queries(d / "q.txt", "0 5 5\n"), "--out",
                          d / "t.npz", *TINY), "12")


@case("damaged stages.json in the work folder", "traceback")
def _(e: Env, d: Path):
    v = video_file(d / "in.avi")
    args = ["track", v, "--queries", queries(d / "q.txt"), "--out", d / "t.npz", "--work",
            d / "w", *TINY]
    e.ompp(*args)
    (d / "w" / "scene" / "stages.json").write_text('{"frames": "ab')
    r = e.ompp(*args)
    if r.rc == 0 and "damaged" in r.out + r.err:
        return "ok", "remade with a warning"
    return ("traceback" if r.traceback else "misleading"), r.last()


@case("damaged meta.json in the work folder", "traceback")
def _(e: Env, d: Path):
    v = video_file(d / "in.avi")
    args = ["track", v, "--queries", queries(d / "q.txt"), "--out", d / "t.npz", "--work",
            d / "w", *TINY]
    e.ompp(*args)
    (d / "w" / "scene" / "meta.json").write_text("")
    r = e.ompp(*args)
    if r.rc == 0 and ("making it again" in r.out + r.err):
        return "ok", "remade with a warning"
    return ("traceback" if r.traceback else "misleading"), r.last()


@case("a pool .npy cut short in the work folder", "traceback")
def _(e: Env, d: Path):
    v = video_file(d / "in.avi")
    args = ["track", v, "--queries", queries(d / "q.txt"), "--out", d / "t.npz", "--work",
            d / "w", *TINY, "--seed", "3"]
    e.ompp(*args)
    pool = sorted((d / "w" / "scene" / "pools").glob("*.npy"))[0]
    pool.write_bytes(pool.read_bytes()[:100])
    r = e.ompp(*args, "--set", "train.iterations=31")
    if r.rc == 0 and "making it again" in r.out + r.err:
        return "ok", "remade with a warning"
    return ("traceback" if r.traceback else "misleading"), r.last()


@case("queries .npy cut short", "traceback")
def _(e: Env, d: Path):
    np.save(d / "q.npy", np.zeros((50, 3)))
    (d / "q.npy").write_bytes((d / "q.npy").read_bytes()[:200])
    return refused(e.ompp("track", video_file(d / "in.avi"), "--queries", d / "q.npy",
                          "--out", d / "t.npz", *TINY), "q.npy")


@case("--supervise tracks .npz cut short", "traceback")
def _(e: Env, d: Path):
    np.savez(d / "s.npz", tracks=np.zeros((5, 8, 2), np.float32),
             occluded=np.zeros((5, 8), bool), queries=np.zeros((5, 3)))
    (d / "s.npz").write_bytes((d / "s.npz").read_bytes()[:300])
    return refused(e.ompp("track", video_file(d / "in.avi"), "--queries", queries(d / "q.txt"),
                          "--out", d / "t.npz", "--supervise", d / "s.npz", *TINY), "s.npz")


@case("eval: annotations.npz cut short", "traceback")
def _(e: Env, d: Path):
    ds = annotated_dataset(d)
    a = ds / "clip" / "annotations.npz"
    a.write_bytes(a.read_bytes()[:200])
    return refused(e.ompp("eval", ds, "--work", d / "w", "--no-baseline", *TINY),
                   "annotations")


@case("Tracks.load of an empty file", "traceback")
def _(e: Env, d: Path):
    (d / "t.npz").write_bytes(b"")
    r = e.python(f"from ompp import Tracks\ntry:\n    Tracks.load({str(d / 't.npz')!r})\n"
                 "except ValueError as x:\n    print('refused:', x)")
    if r.out.startswith("refused"):
        return "refused", r.out.strip()[:150]
    return ("traceback" if r.traceback else "misleading"), r.last()


@case("a legal 250-character --out", "late error")
def _(e: Env, d: Path):
    out = d / ("t" * 246 + ".npz")
    r = e.ompp("track", video_file(d / "in.avi"), "--queries", queries(d / "q.txt"),
               "--out", out, "--work", d / "w", *TINY)
    if r.rc == 0 and out.exists():
        return "ok", "written"
    return ("traceback" if r.traceback else "late"), r.last()


@case("a 300-character --out (too long)", "late error")
def _(e: Env, d: Path):
    out = d / ("t" * 296 + ".npz")
    r = e.ompp("track", video_file(d / "in.avi"), "--queries", queries(d / "q.txt"),
               "--out", out, "--work", d / "w", *TINY)
    verdict, detail = refused(r, "long")
    if verdict == "refused" and (d / "w").exists():
        return "late", detail
    return verdict, detail


@case("--work names a file", "misleading")
def _(e: Env, d: Path):
    (d / "w").write_text("x")
    return refused(e.ompp("track", video_file(d / "in.avi"), "--queries", queries(d / "q.txt"),
                          "--out", d / "t.npz", "--work", d / "w", *TINY), "file")


@case("a folder of the work folder replaced by a file", "misleading")
def _(e: Env, d: Path):
    v = video_file(d / "in.avi")
    args = ["track", v, "--queries", queries(d / "q.txt"), "--out", d / "t.npz", "--work",
            d / "w", *TINY]
    e.ompp(*args)
    shutil.rmtree(d / "w" / "fit")
    (d / "w" / "fit").write_text("in the way")
    r = e.ompp(*args, "--seed", "9")
    if r.traceback:
        return "traceback", r.last()
    if r.rc != 0 and "free the space" in r.err:
        return "misleading", r.last()
    return ("refused" if r.one_line_error else "misleading"), r.last()


@case("work folder held by another live run", "misleading")
def _(e: Env, d: Path):
    (d / "w").mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-P", "-c", "import sys, time; from ompp.run.workdir import work_folder\n"
         f"with work_folder({str(d / 'w')!r}, log=lambda m: None):\n"
         "    print('held', flush=True); time.sleep(60)"],
        env=dict(os.environ, PYTHONPATH=str(e.code)), stdout=subprocess.PIPE, text=True)
    try:
        holder.stdout.readline()
        r = e.ompp("track", video_file(d / "in.avi"), "--queries", queries(d / "q.txt"),
                   "--out", d / "t.npz", "--work", d / "w", *TINY)
    finally:
        holder.kill()
        holder.wait()
    return refused(r, ".ompp.lock")


@case("lock file naming an unrelated live process (pid 1)", "misleading")
def _(e: Env, d: Path):
    (d / "w").mkdir()
    (d / "w" / ".ompp.lock").write_text("1")
    r = e.ompp("track", video_file(d / "in.avi"), "--queries", queries(d / "q.txt"),
               "--out", d / "t.npz", "--work", d / "w", *TINY)
    if r.rc == 0:
        return "ok", "taken over: " + next((ln for ln in r.out.splitlines() if "lock" in ln),
                                           "")[:100]
    return refused(r, ".ompp.lock")


@case("track-many: two inputs with one name", "data lost")
def _(e: Env, d: Path):
    a = video_file((d / "x").mkdir() or d / "x" / "clip.avi")
    b = video_file((d / "y").mkdir() or d / "y" / "clip.avi", n=10)
    r = e.ompp("track-many", a, b, "--queries", queries(d / "q.txt"), "--out", d / "o", *TINY)
    return refused(r, "clip")
