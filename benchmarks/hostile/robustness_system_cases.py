"""The hand-written hostile cases of the system around a run, registered with
``robustness_kit.case`` when imported (``robustness_cases.py`` runs them): the environment,
machine resources, paths of the wrong kind, damage a decoder reports, the Python API and
its public names, file contents of the wrong type, settings and work-folder files."""

from __future__ import annotations

import pickle
import textwrap
from pathlib import Path

import cv2
import numpy as np

from benchmarks.hostile.robustness_kit import (
    TINY, Env, Run, annotated_dataset, case, frames_folder, queries, refused, video_file)


def api(e: Env, body: str, words: str = "", env: dict | None = None) -> tuple[str, str]:
    """Run ``body`` (Python, with ``ompp`` and ``np`` imported) that should raise
    ``ompp.InputError`` naming ``words``."""
    code = ("import ompp, numpy as np\ntry:\n" + textwrap.indent(body, "    ")
            + "\nexcept ompp.InputError as x:\n    print('refused:', x)\n"
            "else:\n    print('accepted')\n")
    r = e.python(code, env)
    if r.rc < 0:
        return "signal", f"killed by signal {-r.rc}"
    if r.traceback:
        return "traceback", r.last()
    last = (r.out.strip().splitlines() or [""])[-1]
    if last.startswith("refused:") and words.lower() in last.lower():
        return "refused", last[:150]
    if last == "accepted":
        return "silently wrong", "accepted"
    return "misleading", last[:150] or r.last()


def run_ok(r: Run, words: str = "") -> tuple[str, str]:
    """A run that should finish (exit 0), saying ``words`` on the way."""
    if r.rc < 0:
        return "signal", f"killed by signal {-r.rc}"
    if r.traceback:
        return "traceback", r.last()
    text = r.out + r.err
    if r.rc == 0 and words.lower() in text.lower():
        said = next((ln for ln in text.splitlines() if words and words.lower() in ln.lower()),
                    "finished")
        return "ok", said[:150]
    return "misleading", f"exit {r.rc}: {r.last()}"


def track(e: Env, d: Path, *extra, video: Path | None = None, env=None) -> Run:
    v = video if video is not None else video_file(d / "in.avi")
    return e.ompp("track", v, "--queries", queries(d / "q.txt"), "--out", d / "t.npz",
                  "--work", d / "w", *TINY, *extra, env=env)


def damaged_jpeg(path: Path) -> None:
    """Overwrite bytes in the middle of a JPEG's scan data, its end marker intact."""
    data = bytearray(path.read_bytes())
    sos = data.rfind(b"\xff\xda")
    mid = (sos + len(data)) // 2
    data[mid:mid + 30] = b"\xff\xd0" * 15
    path.write_bytes(bytes(data))


# ---- environment ----------------------------------------------------------------------

for var, value in (("OMPP_PROGRESS", "fancy"), ("OMPP_NUMBA", "maybe"),
                   ("OMPP_BLOCK_KERNEL", "2")):
    @case(f"environment {var}={value}", "environment")
    def _(e: Env, d: Path, var=var, value=value):
        return refused(track(e, d, env={var: value}), var)


@case("environment OMPP_DATA names a file", "environment")
def _(e: Env, d: Path):
    (d / "afile").write_text("x")
    return api(e, "from ompp.evaluation.datasets import data_root\ndata_root()", "OMPP_DATA",
               env={"OMPP_DATA": str(d / "afile")})


@case("environment OMPP_OFFLINE=sure", "environment")
def _(e: Env, d: Path):
    return api(e, "from data_prep.weights import offline\noffline()", "OMPP_OFFLINE",
               env={"OMPP_OFFLINE": "sure"})


@case("environment COLUMNS=abc (a display hint)", "environment")
def _(e: Env, d: Path):
    return run_ok(track(e, d, env={"COLUMNS": "abc", "OMPP_PROGRESS": "bar"}), "wrote")


# ---- machine resources ----------------------------------------------------------------

@case("--threads 1000000", "resources")
def _(e: Env, d: Path):
    return run_ok(track(e, d, "--threads", "1000000"), "warning: --threads")


@case("--threads 0", "resources")
def _(e: Env, d: Path):
    return refused(track(e, d, "--threads", "0"), "--threads")


@case("track-many --jobs 100000", "resources")
def _(e: Env, d: Path):
    v = video_file(d / "a.avi")
    r = e.ompp("track-many", v, "--queries", queries(d / "q.txt"), "--out", d / "o",
               "--jobs", "100000", *TINY)
    return run_ok(r, "warning: --jobs")


# ---- paths of the wrong kind ----------------------------------------------------------

@case("eval: the dataset is a file", "paths")
def _(e: Env, d: Path):
    (d / "ds.txt").write_text("x")
    return refused(e.ompp("eval", d / "ds.txt", "--work", d / "w", "--no-baseline", *TINY),
                   "is a file")


@case("track --queries names a folder", "paths")
def _(e: Env, d: Path):
    (d / "qdir").mkdir()
    v = video_file(d / "in.avi")
    return refused(e.ompp("track", v, "--queries", d / "qdir", "--out", d / "t.npz", *TINY),
                   "is a folder")


@case("the input lies under a file", "paths")
def _(e: Env, d: Path):
    (d / "afile").write_text("x")
    return refused(track(e, d, video=d / "afile" / "in.mp4"), "is a file, not a folder")


@case("--out lies under a file: refused before any work", "paths")
def _(e: Env, d: Path):
    (d / "afile").write_text("x")
    r = e.ompp("track", video_file(d / "in.avi"), "--queries", queries(d / "q.txt"),
               "--out", d / "afile" / "t.npz", "--work", d / "w", *TINY)
    verdict, detail = refused(r, "afile")
    return ("late", detail) if verdict == "refused" and (d / "w").exists() else (verdict,
                                                                                  detail)


@case("--supervise names a folder", "paths")
def _(e: Env, d: Path):
    (d / "sdir").mkdir()
    return refused(track(e, d, "--supervise", d / "sdir"), "is a folder")


# ---- damage the decoder reports -------------------------------------------------------

@case("a JPEG frame damaged in its middle, end marker intact", "decoding")
def _(e: Env, d: Path):
    f = frames_folder(d / "f", n=6)
    for p in sorted(f.iterdir()):
        img = cv2.imread(str(p))
        cv2.imwrite(str(p.with_suffix(".jpg")), img)
        p.unlink()
    damaged_jpeg(sorted(f.iterdir())[3])
    return refused(track(e, d, video=f), "damaged")


@case("an AVI with one frame damaged: a warning names it", "decoding")
def _(e: Env, d: Path):
    v = video_file(d / "in.avi")
    data = bytearray(v.read_bytes())
    sos = [i for i in range(len(data) - 1) if data[i] == 0xFF and data[i + 1] == 0xDA]
    rng = np.random.default_rng(1)
    data[sos[3] + 60:sos[3] + 200] = rng.integers(0, 255, 140, dtype=np.uint8).tobytes()
    v.write_bytes(bytes(data))
    r = e.ompp("track", v, "--queries", queries(d / "q.txt"), "--out", d / "t.npz",
               "--work", d / "w", *TINY, env={"PYTHONWARNINGS": "default"})
    return run_ok(r, "damage in frame(s) 3")


@case("a PNG frame with a damaged chunk", "decoding")
def _(e: Env, d: Path):
    f = frames_folder(d / "f", n=6)
    p = sorted(f.iterdir())[2]
    data = bytearray(p.read_bytes())
    k = data.find(b"IDAT") + 20
    data[k:k + 8] = bytes(8)
    p.write_bytes(bytes(data))
    return refused(track(e, d, video=f), p.name)


# ---- the Python API and its public names ----------------------------------------------

@case("Tracks.save to a name without .npz", "API")
def _(e: Env, d: Path):
    verdict, detail = api(e, f"t = ompp.Tracks(np.zeros((1, 2, 2)), np.zeros((1, 2), bool), "
                          f"np.zeros((1, 3)))\nt.save({str(d / 'out')!r})", ".npz")
    left = [p.name for p in d.iterdir()]
    if left:
        return "data lost", f"files left behind: {left}"
    return verdict, detail


@case("ompp.track of a one-frame array: the command line's words", "API")
def _(e: Env, d: Path):
    return api(e, "ompp.track(np.zeros((1, 48, 64, 3), np.uint8), [[0, 5, 5]], "
               "preset='tiny', progress=False)", "tracking needs at least 2")


@case("ompp.track grid_size=10**6", "API")
def _(e: Env, d: Path):
    return api(e, "ompp.track(np.zeros((4, 48, 64, 3), np.uint8), grid_size=10**6, "
               "preset='tiny', progress=False)", "at most 64")


@case("ompp.track dense_frame=2.5", "API")
def _(e: Env, d: Path):
    return api(e, "ompp.track(np.zeros((4, 48, 64, 3), np.uint8), dense_frame=2.5, "
               "preset='tiny', progress=False)", "whole number")


@case("ompp.Tracks.load(7)", "API")
def _(e: Env, d: Path):
    return api(e, "ompp.Tracks.load(7)", "expected a path")


@case("ompp.track(video=None)", "API")
def _(e: Env, d: Path):
    return api(e, "ompp.track(None, [[0, 1, 1]], preset='tiny', progress=False)", "video")


@case("the documented error type under its old path", "API")
def _(e: Env, d: Path):
    r = e.python("import warnings\nwarnings.simplefilter('always')\n"
                 "from ompp.errors import OmppInputError, FitError, FitInterrupted\n"
                 "import ompp\nprint(OmppInputError is ompp.InputError, FitError is "
                 "ompp.FitError, FitInterrupted is ompp.FitInterrupted)")
    if r.traceback:
        return "traceback", r.last()
    ok = r.out.strip() == "True True True" and "DeprecationWarning" in r.err
    return ("ok", "same types; " + r.err.strip().splitlines()[-1][:100]) if ok else (
        "misleading", r.out.strip()[:100])


@case("an old README module path (ompp.kernels)", "API")
def _(e: Env, d: Path):
    r = e.python("import warnings\nwarnings.simplefilter('always')\n"
                 "import ompp.kernels, ompp.model.fast.kernels as k\n"
                 "print(ompp.kernels is k)")
    if r.traceback:
        return "traceback", r.last()
    return ("ok", r.err.strip().splitlines()[-1][:120]) if r.out.strip() == "True" else (
        "misleading", r.out)


# ---- file contents of the wrong type --------------------------------------------------

def _queries_npy(e: Env, d: Path, arr, words: str):
    np.save(d / "q.npy", arr)
    return refused(e.ompp("track", video_file(d / "in.avi"), "--queries", d / "q.npy",
                          "--out", d / "t.npz", *TINY), words)


@case("queries .npy of complex numbers", "file contents")
def _(e: Env, d: Path):
    return _queries_npy(e, d, np.array([[0, 10, 10j]]), "real numbers")


@case("queries .npy of text", "file contents")
def _(e: Env, d: Path):
    return _queries_npy(e, d, np.array([["0", "10", "10"]]), "real numbers")


@case("queries text with a NaN", "file contents")
def _(e: Env, d: Path):
    return refused(e.ompp("track", video_file(d / "in.avi"), "--queries",
                          queries(d / "q.txt", "0 nan 10\n"), "--out", d / "t.npz", *TINY),
                   "NaN")


@case("eval: annotations give the width as an array", "file contents")
def _(e: Env, d: Path):
    ds = annotated_dataset(d)
    a = ds / "clip" / "annotations.npz"
    with np.load(a) as z:
        arrays = dict(z)
    arrays["width"] = np.array([64, 64])
    np.savez(a, **arrays)
    return refused(e.ompp("eval", ds, "--work", d / "w", "--no-baseline", *TINY),
                   "annotations")


@case("eval: a TAP-Vid pickle with text points", "file contents")
def _(e: Env, d: Path):
    video = {"video": np.zeros((4, 32, 32, 3), np.uint8), "points": np.array([[["a", "b"]] * 4]),
             "occluded": np.zeros((1, 4), bool)}
    (d / "tapvid.pkl").write_bytes(pickle.dumps({"clip": video}))
    return refused(e.ompp("eval", d / "tapvid.pkl", "--work", d / "w", "--no-baseline", *TINY),
                   "real numbers")


# ---- settings -------------------------------------------------------------------------

@case("--set train.iterations=1e999", "settings")
def _(e: Env, d: Path):
    return refused(track(e, d, "--set", "train.iterations=1e999"), "train.iterations")


@case("--set with a Python expression", "settings")
def _(e: Env, d: Path):
    marker = d / "ran"
    r = track(e, d, "--set", f"train.seed=__import__('pathlib').Path({str(marker)!r})"
              ".touch()")
    if marker.exists():
        return "silently wrong", "the expression was executed"
    return refused(r, "train.seed")


# ---- work-folder files ----------------------------------------------------------------

@case("a consecutive flow of the work folder cut short", "work folder")
def _(e: Env, d: Path):
    track(e, d)
    mask = sorted((d / "w" / "scene" / "flows").glob("*.mask.npy"))[0]
    mask.write_bytes(mask.read_bytes()[:100])
    return run_ok(track(e, d, "--seed", "4"), "again")


@case("the fit's checkpoint with flipped bytes", "work folder")
def _(e: Env, d: Path):
    track(e, d)
    ck = next((d / "w").rglob("checkpoint.pt"))
    data = bytearray(ck.read_bytes())
    for k in range(len(data) // 3, len(data) // 3 + 64):
        data[k] ^= 0x5A
    ck.write_bytes(bytes(data))
    return run_ok(track(e, d), "wrote")


@case("a batch far larger than the machine's memory", "resources")
def _(e: Env, d: Path):
    return refused(track(e, d, "--set", "train.pairs_per_batch=1000000", "--set",
                         "train.points_per_pair=100000"), "GiB")
