"""The fuzzer's targets: each builds one hostile input from hypothesis draws, feeds it to
one way into ompp, and judges what came back (``Outcome``):

- ``ok``: a result that passes the target's own check;
- ``refused``: ``ompp.InputError`` with a one-line message;
- ``warned``: a result, with a warning that names the damage;
- ``undetectable``: a file changed where its format carries no check (a flipped byte in
  JPEG scan data or BMP pixels decodes to other pixels with no decoder able to tell); the
  reader cannot know, so this is reported, not failed;
- failures: ``traceback`` (any other exception), ``bad message`` (an InputError of several
  lines or none), ``hang`` (over ``HANG_S``), ``silently wrong`` (a result that fails the
  check, or changed data with no word where the format could tell).

``tests/test_fuzz.py`` runs every target under hypothesis with a fixed seed and a bounded
number of examples; ``benchmarks/hostile/robustness_cases.py --fuzz N`` runs N examples over all
of them and reports each class found.
"""

from __future__ import annotations

import contextlib
import io
import os
import pickle
import shutil
import signal
import traceback
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import cv2
import numpy as np
from hypothesis import strategies as st

from ompp.common.errors import OmppInputError

HANG_S = 60
"""An example that runs longer than this is a hang."""

FAILURES = ("traceback", "bad message", "hang", "silently wrong", "signal")

N_FRAMES, WIDTH, HEIGHT = 8, 64, 48
"""The small video the targets pair their inputs with."""


@dataclass(frozen=True)
class Outcome:
    verdict: str
    detail: str = ""

    @property
    def failed(self) -> bool:
        return self.verdict in FAILURES

    @property
    def kind(self) -> str:
        """The class a report groups by: the verdict and, for a traceback, where."""
        return self.verdict + (f": {self.detail.split(':')[0]}" if self.failed else "")


class _Hang(BaseException):
    pass


@contextlib.contextmanager
def _deadline(seconds: int):
    if not hasattr(signal, "SIGALRM"):
        yield
        return

    def ring(*_):
        raise _Hang()
    old = signal.signal(signal.SIGALRM, ring)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _where(e: BaseException) -> str:
    frames = [f for f in traceback.extract_tb(e.__traceback__)
              if "/ompp/" in f.filename or "/data_prep/" in f.filename]
    f = (frames or traceback.extract_tb(e.__traceback__) or [None])[-1]
    at = f"{Path(f.filename).name}:{f.lineno}" if f else "?"
    return f"{type(e).__name__} at {at}: {str(e)[:100]}"


def judge(call: Callable[[], object], check: Callable[[object], str | None] | None = None,
          changed: Callable[[object], str | None] | None = None) -> Outcome:
    """Run ``call`` and judge it. ``check(result)``: None, or what is wrong with a result.
    ``changed(result)``: None where the result is what the undamaged input gives, else
    "undetectable" or "silently wrong" (the input was damaged and no word was said)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with _deadline(HANG_S):
                result = call()
        except OmppInputError as e:
            msg = str(e)
            if not msg.strip() or "\n" in msg.strip() or len(msg) > 2000:
                return Outcome("bad message", f"{len(msg.splitlines())} lines: {msg[:80]!r}")
            return Outcome("refused", msg[:120])
        except _Hang:
            return Outcome("hang", f"over {HANG_S} s")
        except Exception as e:  # noqa: BLE001 - every other exception is a finding
            if os.environ.get("OMPP_FUZZ_TRACEBACKS"):
                traceback.print_exc()
            return Outcome("traceback", _where(e))
    wrong = check(result) if check else None
    if wrong:
        return Outcome("silently wrong", wrong)
    said = [str(w.message) for w in caught if "damage" in str(w.message)]
    if said:
        return Outcome("warned", said[0][:120])
    if changed is not None:
        how = changed(result)
        if how:
            return Outcome(how, "the result differs from the undamaged input's, no word said")
    return Outcome("ok")


# ---- hostile bytes and values ------------------------------------------------------------

def mutate(data: st.DataObject, raw: bytes) -> tuple[bytes, str]:
    """A damaged copy of ``raw`` and what was done: cut, flipped bytes, a new header, an
    inserted or zeroed range, or nothing."""
    # untouched half the time: the intact input's result is checked as well
    how = data.draw(st.sampled_from(["none"] * 6 + ["truncate", "flip", "header", "insert",
                                                    "zero", "empty"]))
    b = bytearray(raw)
    if how == "truncate" and len(b) > 1:
        b = b[:data.draw(st.integers(0, len(b) - 1))]
    elif how == "flip" and b:
        for _ in range(data.draw(st.integers(1, 8))):
            k = data.draw(st.integers(0, len(b) - 1))
            b[k] ^= data.draw(st.integers(1, 255))
    elif how == "header" and b:
        n = min(len(b), data.draw(st.integers(1, 64)))
        b[:n] = data.draw(st.binary(min_size=n, max_size=n))
    elif how == "insert":
        k = data.draw(st.integers(0, len(b)))
        b[k:k] = data.draw(st.binary(min_size=1, max_size=64))
    elif how == "zero" and b:
        k = data.draw(st.integers(0, len(b) - 1))
        b[k:k + data.draw(st.integers(1, 256))] = bytes(min(256, len(b) - k))
    elif how == "empty":
        b = bytearray()
    return bytes(b), how


DTYPES = ["float64", "float32", "float16", "int64", "int8", "uint8", "bool", "complex64",
          "U3", "S2", "object", "V4"]
NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                    st.integers(-2 ** 70, 2 ** 70), st.sampled_from([0, -1, 1, 7, 8, 63, 64]))


def hostile_array(data: st.DataObject, shape_hint: tuple[int, ...]) -> np.ndarray:
    """An array near ``shape_hint`` (right, one axis off, other rank, empty) of any dtype,
    with hostile values."""
    kind = data.draw(st.sampled_from(["right"] * 4 + ["axis", "rank", "empty", "scalar"]))
    shape = list(shape_hint)
    if kind == "axis" and shape:
        k = data.draw(st.integers(0, len(shape) - 1))
        shape[k] = data.draw(st.integers(0, 9))
    elif kind == "rank":
        shape = [data.draw(st.integers(1, 4)) for _ in range(data.draw(st.integers(0, 4)))]
    elif kind == "empty":
        shape = [0] + shape[1:]
    elif kind == "scalar":
        shape = []
    dtype = data.draw(st.sampled_from(DTYPES + ["float64"] * 12))
    n = int(np.prod(shape)) if shape else 1
    tame = data.draw(st.booleans())   # half the arrays hold ordinary small values
    values = (data.draw(st.lists(st.integers(0, 7) if tame else NUMBERS, min_size=n,
                                 max_size=n)) if n <= 64 else None)
    if values is None:
        a = np.random.default_rng(data.draw(st.integers(0, 99))).normal(size=shape) * 40
    else:
        a = np.array([float(v) for v in values], np.float64).reshape(shape)
    if dtype == "object":
        return a.astype(object)
    if dtype.startswith(("U", "S", "V")):
        return np.zeros(shape, dtype)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return a.astype(dtype)


def _small_frames(seed: int = 0, n: int = N_FRAMES) -> np.ndarray:
    rng = np.random.default_rng(seed)
    base = cv2.GaussianBlur((rng.random((HEIGHT, WIDTH, 3)) * 255).astype(np.uint8), (5, 5), 0)
    return np.stack([np.roll(base, 2 * k, 1) for k in range(n)])


# ---- the targets -------------------------------------------------------------------------

def _queries_check(q) -> str | None:
    q = np.asarray(q)
    if q.ndim != 2 or q.shape[1] != 3 or not np.isfinite(q).all():
        return f"queries accepted as shape {q.shape}"
    t = q[:, 0]
    if (t < 0).any() or (t > N_FRAMES - 1).any() or (t != np.round(t)).any():
        return "a query frame outside the video was accepted"
    return None


def queries_text(data, tmp: Path) -> Outcome:
    from ompp.tracking.inference import validate_queries
    from ompp.tracking.queries import load_queries
    hostile = st.one_of(NUMBERS.map(str), st.sampled_from(["", "nan", "inf", "-", "1e309",
                                                           "t", "x", "0x1f", "٣", "1,5"]))
    tame = st.lists(st.integers(0, 9).map(str), min_size=3, max_size=3)
    rows = data.draw(st.lists(st.one_of(tame, tame, st.lists(hostile, min_size=1,
                                                                 max_size=5)), max_size=6))
    sep = data.draw(st.sampled_from([" ", ",", "\t", ";", ", "]))
    head = data.draw(st.one_of(st.none(), st.permutations(["t", "x", "y"]).map(list),
                               st.lists(st.sampled_from(["t", "x", "y", "frame", "u", "time",
                                                         "#"]), max_size=4)))
    lines = ([sep.join(head)] if head is not None else []) + [sep.join(r) for r in rows]
    raw, _ = mutate(data, "\n".join(lines).encode())
    path = tmp / ("q" + data.draw(st.sampled_from([".txt", ".csv"])))
    path.write_bytes(raw)
    return judge(lambda: validate_queries(load_queries(path), N_FRAMES, WIDTH, HEIGHT),
                 _queries_check)


def queries_npy(data, tmp: Path) -> Outcome:
    from ompp.tracking.inference import validate_queries
    from ompp.tracking.queries import load_queries
    buf = io.BytesIO()
    np.save(buf, hostile_array(data, (3, 3)), allow_pickle=True)
    raw, _ = mutate(data, buf.getvalue())
    path = tmp / "q.npy"
    path.write_bytes(raw)
    return judge(lambda: validate_queries(load_queries(path), N_FRAMES, WIDTH, HEIGHT),
                 _queries_check)


def tracks_npz(data, tmp: Path) -> Outcome:
    from ompp.tracking.tracks import Tracks
    shapes = {"tracks": (2, 5, 2), "occluded": (2, 5), "queries": (2, 3),
              "confidence": (2, 5), "grid_shape": (2,)}
    keys = data.draw(st.one_of(
        st.just(["tracks", "occluded", "queries"]),
        st.lists(st.sampled_from(sorted(shapes)), unique=True, max_size=5)))
    arrays = {k: hostile_array(data, shapes[k]) for k in keys}
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    raw, _ = mutate(data, buf.getvalue())
    path = tmp / "t.npz"
    path.write_bytes(raw)

    def check(t) -> str | None:
        if t.tracks.dtype != np.float32 or t.occluded.dtype != bool:
            return f"tracks read as {t.tracks.dtype}, occluded as {t.occluded.dtype}"
        return None
    return judge(lambda: Tracks.load(path), check)


FRAME_FORMATS = {".png": True, ".jpg": False, ".bmp": False}
"""Frame formats and whether they carry a checksum a decoder tests (PNG's CRC per chunk)."""


def frames_folder(data, tmp: Path) -> Outcome:
    from data_prep.video import read_video
    suffix = data.draw(st.sampled_from(sorted(FRAME_FORMATS)))
    frames = _small_frames(data.draw(st.integers(0, 3)), data.draw(st.integers(2, 3)))
    folder = tmp / "frames"
    folder.mkdir()
    files = []
    for k, f in enumerate(frames):
        ok, enc = cv2.imencode(suffix, f[..., ::-1])
        files.append((folder / f"f_{k}{suffix}", enc.tobytes()))
    k = data.draw(st.integers(0, len(files) - 1))
    raw, how = mutate(data, files[k][1])
    files[k] = (files[k][0], raw)
    for p, b in files:
        p.write_bytes(b)
    clean = None
    if how != "none":
        clean = cv2.imdecode(np.frombuffer(_orig(frames[k], suffix), np.uint8), 1)[..., ::-1]

    def changed(v) -> str | None:
        if clean is None or np.array_equal(v[k], clean):
            return None
        return "undetectable" if how in ("flip", "zero", "insert") and not FRAME_FORMATS[
            suffix] else "silently wrong"
    return judge(lambda: read_video(folder), _video_check, changed)


def _orig(frame: np.ndarray, suffix: str) -> bytes:
    return cv2.imencode(suffix, frame[..., ::-1])[1].tobytes()


def _video_check(v) -> str | None:
    if v.ndim != 4 or v.shape[-1] != 3 or v.dtype != np.uint8 or len(v) < 2:
        return f"video read as {v.shape} {v.dtype}"
    return None


_VIDEO_CACHE: dict[str, bytes] = {}


def _video_bytes(tmp: Path, four: str, suffix: str) -> bytes:
    key = four + suffix
    if key not in _VIDEO_CACHE:
        p = tmp / f"clean{suffix}"
        w = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*four), 10, (WIDTH, HEIGHT))
        for f in _small_frames():
            w.write(f[..., ::-1])
        w.release()
        _VIDEO_CACHE[key] = p.read_bytes()
        p.unlink()
    return _VIDEO_CACHE[key]


def video_file(data, tmp: Path) -> Outcome:
    from data_prep.video import read_video
    four, suffix = data.draw(st.sampled_from([("MJPG", ".avi"), ("mp4v", ".mp4")]))
    clean = _video_bytes(tmp, four, suffix)
    raw, how = mutate(data, clean)
    path = tmp / f"v{suffix}"
    path.write_bytes(raw)
    ref = None
    if how != "none":
        (tmp / f"ref{suffix}").write_bytes(clean)
        ref = read_video(tmp / f"ref{suffix}")

    def changed(v) -> str | None:
        if ref is None or (v.shape == ref.shape and np.array_equal(v, ref)):
            return None
        if len(v) < len(ref) - 2:
            return "silently wrong"   # frames lost without a word
        return "undetectable"
    return judge(lambda: read_video(path), _video_check, changed)


def _frames_dir(folder: Path, n: int = 3) -> Path:
    (folder / "frames").mkdir(parents=True)
    for k, f in enumerate(_small_frames(n=n)):
        cv2.imwrite(str(folder / "frames" / f"{k:05d}.png"), f[..., ::-1])
    return folder


def annotations(data, tmp: Path) -> Outcome:
    from ompp.evaluation.datasets import load_annotated
    folder = _frames_dir(tmp / "clip")
    shapes = {"points": (2, 3, 2), "occluded": (2, 3), "width": (), "height": ()}
    arrays = {}
    for k in data.draw(st.one_of(st.just(sorted(shapes)), st.lists(
            st.sampled_from(sorted(shapes)), unique=True, min_size=2))):
        arrays[k] = (np.array(data.draw(st.sampled_from([WIDTH, HEIGHT, 0, -1, 1e12])))
                     if not shapes[k] and data.draw(st.booleans()) else
                     hostile_array(data, shapes[k]))
    if data.draw(st.booleans()):   # a whole, valid file half the time (then maybe damaged)
        arrays = dict(points=np.full((2, 3, 2), 5.0), occluded=np.zeros((2, 3), bool),
                      width=np.array(WIDTH), height=np.array(HEIGHT))
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    raw, _ = mutate(data, buf.getvalue())
    (folder / "annotations.npz").write_bytes(raw)

    def check(v) -> str | None:
        if v.points.shape[:2] != v.occluded.shape or (v.width, v.height) != (WIDTH, HEIGHT):
            return f"annotations read as {v.points.shape}, {v.occluded.shape}"
        return None
    return judge(lambda: load_annotated(folder), check)


def badja(data, tmp: Path) -> Outcome:
    from ompp.evaluation.badja import BADJA_FILE, load_joint_video
    folder = _frames_dir(tmp / "dog")
    shapes = {"frame_idx": (2,), "joints_xy": (2, 4, 2), "visible": (2, 4), "seg_area": (2,),
              "n_frames": ()}
    keys = data.draw(st.one_of(st.just(sorted(shapes)), st.lists(
        st.sampled_from(sorted(shapes)), unique=True, min_size=3)))
    arrays = {k: hostile_array(data, shapes[k]) for k in keys}
    if "n_frames" in arrays and data.draw(st.booleans()):
        arrays["n_frames"] = np.array(3)
    if data.draw(st.booleans()):   # a whole, valid file half the time (then maybe damaged)
        arrays = dict(frame_idx=np.array([0, 2]), joints_xy=np.full((2, 4, 2), 5.0),
                      visible=np.ones((2, 4), bool), seg_area=np.ones(2),
                      n_frames=np.array(3))
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    raw, _ = mutate(data, buf.getvalue())
    (folder / BADJA_FILE).write_bytes(raw)

    def check(v) -> str | None:
        if (v.frame_idx < 0).any() or v.joints.shape[:2] != v.visible.shape:
            return f"joints read with frames {v.frame_idx.tolist()[:4]}"
        return None
    return judge(lambda: load_joint_video(folder), check)


def tapvid_pickle(data, tmp: Path) -> Outcome:
    from ompp.evaluation.tapvid_pickle import read_tapvid_pickle
    video = {"video": hostile_array(data, (2, 8, 8, 3)) if data.draw(st.booleans())
             else _small_frames(n=2)[:, :8, :8],
             "points": hostile_array(data, (3, 2, 2)),
             "occluded": hostile_array(data, (3, 2))}
    for k in data.draw(st.lists(st.sampled_from(sorted(video)), unique=True, max_size=2)):
        video.pop(k)
    entry = data.draw(st.sampled_from(["dict", "list", "bare", "nested", "string"]))
    obj = {"dict": {"clip": video}, "list": [video], "bare": video,
           "nested": {"clip": {"clip": video}}, "string": "not videos"}[entry]
    raw, _ = mutate(data, pickle.dumps(obj, protocol=data.draw(st.integers(2, 5))))
    path = tmp / "tapvid.pkl"
    path.write_bytes(raw)

    def check(videos) -> str | None:
        for v in videos:
            if v.frames.dtype != np.uint8 or v.points.shape[:2] != v.occluded.shape:
                return f"video read as {v.frames.dtype} {v.points.shape}"
        return None
    return judge(lambda: read_tapvid_pickle(path), check)


def _field_names(cfg, prefix="") -> list[str]:
    import dataclasses
    out = []
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if dataclasses.is_dataclass(v):
            out += _field_names(v, prefix + f.name + ".")
        else:
            out.append(prefix + f.name)
    return out


def settings(data, tmp: Path) -> Outcome:
    from ompp.cli.settings import parse_settings
    from ompp.config import TrackerConfig, preset, with_fields
    base = preset("tiny")
    names = _field_names(base)
    name = data.draw(st.one_of(st.sampled_from(names), st.sampled_from(names).map(
        lambda n: n[:-1]), st.text(max_size=12)))
    value = data.draw(st.one_of(NUMBERS.map(repr), st.sampled_from(
        ["None", "True", "'text'", "(1, 2)", "[]", "()", "{}", "1e999", "-0", "nan",
         "(8, 'a')", "__import__('os')", "", "=", "1;2"]), st.text(max_size=8)))

    def run():
        cfg = with_fields(base, parse_settings([f"{name}={value}"]))
        return cfg

    def check(cfg) -> str | None:
        return None if isinstance(cfg, TrackerConfig) else f"config became {type(cfg)}"
    return judge(run, check)


ENV_READERS: dict[str, Callable[[], object]] = {}


def _env_readers() -> dict[str, Callable[[], object]]:
    if not ENV_READERS:
        from data_prep.weights import offline
        from ompp.common.progress import _chosen
        from ompp.evaluation.datasets import data_root
        from ompp.config import tiny
        from ompp.run.environment import backend_settings
        ENV_READERS.update({
            "OMPP_NUMBA": lambda: backend_settings(tiny()),
            "OMPP_BLOCK_KERNEL": lambda: backend_settings(tiny()),
            "OMPP_PROGRESS": _chosen,
            "OMPP_OFFLINE": offline, "HF_HUB_OFFLINE": offline,
            "OMPP_DATA": data_root,
        })
    return ENV_READERS


def environment(data, tmp: Path) -> Outcome:
    readers = _env_readers()
    name = data.draw(st.sampled_from(sorted(readers)))
    value = data.draw(st.one_of(st.text(max_size=10), NUMBERS.map(str), st.sampled_from(
        ["0", "1", "yes", "off", "bar", "-3", str(tmp / "afile"), str(tmp)])))
    if "\x00" in value:
        value = value.replace("\x00", "")
    (tmp / "afile").write_text("x")
    before = os.environ.get(name)
    os.environ[name] = value
    try:
        return judge(readers[name])
    finally:
        if before is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = before


def resources(data, tmp: Path) -> Outcome:
    import torch

    from ompp.cli import _check_resources
    from ompp.cli.parser import parser
    flag = data.draw(st.sampled_from(["--threads", "--jobs"]))
    value = data.draw(st.one_of(st.integers(-5, 10 ** 7).map(str), st.sampled_from(
        ["1e9", "2.5", "", "abc", "99999999999999999999"])))
    before = torch.get_num_threads()

    def run():
        try:
            args = parser().parse_args(["eval", str(tmp), flag, value])
        except SystemExit as e:
            # argparse's own one-line refusal of a malformed number
            raise OmppInputError(f"{flag} {value!r}: refused by the parser") from e
        _check_resources(args)
        return args

    def check(args) -> str | None:
        n = getattr(args, flag.lstrip("-"))
        return None if 1 <= n <= 4 * (os.cpu_count() or 1) else f"{flag} kept as {n}"
    try:
        with contextlib.redirect_stderr(io.StringIO()):
            return judge(run, check)
    finally:
        torch.set_num_threads(before)


def api_arguments(data, tmp: Path) -> Outcome:
    """``ompp.track`` with one hostile argument among valid ones: refused before any work."""
    import ompp
    frames = _small_frames()
    args = dict(video=frames, queries=np.array([[0, 10.0, 10.0]]), preset="tiny",
                progress=False, work=tmp / "w")
    which = data.draw(st.sampled_from(["video", "queries", "grid_size", "preset", "seed",
                                       "device", "work", "dense_frame", "config", "rrd",
                                       "supervise"]))
    if which == "video":
        args["video"] = data.draw(st.one_of(
            st.just(frames[:1]),
            st.sampled_from([str(tmp / "missing.mp4"), str(tmp / "afile"), "", 3, None]),
            st.just(None).map(lambda _: hostile_array(data, (2, HEIGHT, WIDTH, 3)))))
    elif which == "queries":
        args["queries"] = data.draw(st.one_of(
            st.just(None).map(lambda _: hostile_array(data, (2, 3))),
            st.sampled_from(["nope.txt", [[0, 1e9, 1]], [[99, 1, 1]], [[0.5, 1, 1]], [],
                             "x"])))
    elif which == "grid_size":
        args.pop("queries")
        args["grid_size"] = data.draw(st.sampled_from([0, -3, 10 ** 6, 2.5, "4", None]))
        if args["grid_size"] is None:
            args["grid_size"] = 0
    elif which == "dense_frame":
        args.pop("queries")
        args["dense_frame"] = data.draw(st.sampled_from([-1, 99, 2.5, "0"]))
    else:
        args[which] = data.draw(st.sampled_from({
            "preset": ["nope", "", 3, None],
            "seed": [-5, 2 ** 80, "seed", 1.5],
            "device": ["gpu", "cuda:9", "", 5],
            "work": [str(tmp / "afile"), str(tmp / "afile" / "below")],
            "config": ["cpu", 3, {"train": 1}],
            "rrd": [str(tmp / "afile" / "r.rrd"), str(tmp), str(tmp / "r.txt")],
            "supervise": [str(tmp / "afile"), str(tmp / "missing.npz"), 7],
        }[which]))
    (tmp / "afile").write_text("x")
    if which == "preset" and args["preset"] is None:
        args["preset"] = "none"
    if which in ("video", "queries") and _acceptable(args["video"], args.get("queries")):
        return Outcome("ok", "a drawn array that is a valid input: not fitted")
    return judge(lambda: ompp.track(**args), lambda r: f"{which}={args[which]!r} was "
                 "accepted: a fit ran")


def _acceptable(video, queries) -> bool:
    """Whether a drawn video array and queries are valid inputs after all (a fit would
    rightly run): uint8 or [0, 1] / [0, 255] frames of at least 2, queries inside them."""
    v, q = np.asarray(video) if not isinstance(video, (str, Path)) else None, queries
    if v is None or v.dtype.kind not in "biuf" or v.ndim != 4 or v.shape[-1] != 3 \
            or len(v) < 2 or not np.isfinite(v).all() or v.min() < 0 or v.max() > 255:
        return False
    try:
        q = np.asarray(q)
    except (TypeError, ValueError):
        return False
    if q.dtype.kind not in "biuf":
        return False
    q = q.astype(np.float64)
    return bool(q.ndim == 2 and q.shape[1] == 3 and len(q) and np.isfinite(q).all()
                and (q[:, 0] == np.round(q[:, 0])).all() and (q[:, 0] >= 0).all()
                and (q[:, 0] < len(v)).all() and (q[:, 1] >= -0.5).all()
                and (q[:, 1] <= v.shape[2] - 0.5).all() and (q[:, 2] >= -0.5).all()
                and (q[:, 2] <= v.shape[1] - 0.5).all())


_SCENE_CACHE: dict[str, Path] = {}


def _prepared(cache: Path) -> Path:
    """A prepared scene of the small video (made once per process)."""
    if "scene" not in _SCENE_CACHE:
        from data_prep.prepare import prepare_scene
        from ompp.config import preset
        root = cache / "scene"
        prepare_scene(_small_frames(), root, preset("tiny").prep, log=lambda m: None)
        _SCENE_CACHE["scene"] = root
    return _SCENE_CACHE["scene"]


def scene_files(data, tmp: Path, cache: Path) -> Outcome:
    """A prepared scene with one of its files damaged, prepared again: the damage is found
    and the stage made again (with a word), never a traceback or a wrong scene."""
    from data_prep.prepare import prepare_scene
    from ompp.config import preset
    root = tmp / "scene"
    shutil.copytree(_prepared(cache), root)
    files = sorted(p for p in root.rglob("*") if p.is_file() and ".lock" not in p.name)
    target = files[data.draw(st.integers(0, len(files) - 1))]
    raw, how = mutate(data, target.read_bytes())
    target.write_bytes(raw)
    said: list[str] = []

    def run():
        return prepare_scene(_small_frames(), root, preset("tiny").prep, log=said.append)

    def check(scene) -> str | None:
        if scene.n_frames != N_FRAMES:
            return f"scene of {scene.n_frames} frames"
        try:
            for i, j in scene.flow_pairs()[:3]:
                scene.pool(i, j)
            scene.depth()
        except OmppInputError:
            return None if any("damaged" in s or "again" in s for s in said) else \
                "damage found only on use"
        return None
    return judge(run, check)


def checkpoint(data, tmp: Path) -> Outcome:
    """A checkpoint file damaged: loading it moves it aside and gives None (a fresh fit),
    or gives the state; never raises."""
    import torch

    from ompp.fit.checkpoint import load_checkpoint
    path = tmp / "checkpoint.pt"
    buf = io.BytesIO()
    torch.save({"step": 3, "fingerprint": "f", "model": {"w": torch.zeros(4)}}, buf)
    raw, _ = mutate(data, buf.getvalue())
    path.write_bytes(raw)

    def check(state) -> str | None:
        if state is not None and not (isinstance(state, dict) and state.get("step") == 3):
            return f"a damaged checkpoint loaded as {type(state).__name__}"
        return None
    return judge(lambda: load_checkpoint(path, "f", log=lambda m: None), check)


CLI_FLAGS = {
    "--threads": ["0", "-1", "1", "2", "1000000", "abc", "1.5", ""],
    "--grid": ["0", "1", "3", "100000", "-2", "x"], "--grid-frame": ["0", "7", "8", "-1", "q"],
    "--iterations": ["0", "1", "-5", "1e3", "99999999999"], "--seed": ["-1", "0", "2**64", "x"],
    "--fps": ["0", "-3", "nan", "inf", "25"], "--trail": ["-1", "0", "5", "x"],
    "--overlay-tracks": ["-1", "0", "3", "a"], "--device": ["cpu", "gpu", "cuda:7", ""],
    "--preset": ["tiny", "nope", ""], "--set": ["train.iterations=1", "train.x=1", "=", "a"],
}
"""``ompp track`` flags and values to draw from: hostile ones beside valid ones."""


def cli_flags(data, tmp: Path) -> Outcome:
    """``ompp track`` in a fresh process with one or two drawn flag values: a one-line
    refusal or a finished run, never a traceback or a signal (a thread count in the
    millions once ended in SIGSEGV)."""
    import subprocess
    import sys
    from data_prep.video import write_video
    video = tmp / "in.avi"
    write_video(video, _small_frames(), 10)
    flags = data.draw(st.lists(st.sampled_from(sorted(CLI_FLAGS)), min_size=1, max_size=2,
                               unique=True))
    args = ["track", str(video), "--out", str(tmp / "t.npz"), "--preset", "tiny", "--set",
            "train.iterations=2"]
    if "--grid" not in flags:
        args += ["--grid", "2"]
    for f in flags:
        args += [f, data.draw(st.sampled_from(CLI_FLAGS[f]))]
    main = "import sys; from ompp.cli import main; sys.exit(main(sys.argv[1:]))"
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONWARNINGS="ignore")
    try:
        p = subprocess.run([sys.executable, "-P", "-c", main, *args], capture_output=True,
                           text=True, timeout=HANG_S * 3, env=env, cwd=tmp)
    except subprocess.TimeoutExpired:
        return Outcome("hang", " ".join(args[6:]))
    shown = " ".join(args[7:])
    if p.returncode < 0:
        return Outcome("signal", f"signal {-p.returncode}: {shown}")
    if "Traceback (most recent call last)" in p.stderr:
        return Outcome("traceback", p.stderr.strip().splitlines()[-1][:100] + f" ({shown})")
    errors = [ln for ln in p.stderr.splitlines() if ln.startswith("ompp: error")]
    if p.returncode == 0:
        ok = (tmp / "t.npz").exists()
        return Outcome("ok" if ok else "silently wrong", shown)
    if len(errors) == 1:
        return Outcome("refused", errors[0][:120])
    return Outcome("bad message", f"exit {p.returncode}, {len(errors)} error lines ({shown})")


TARGETS: dict[str, tuple[Callable, int]] = {
    "queries text": (queries_text, 8), "queries .npy": (queries_npy, 8),
    "tracks .npz": (tracks_npz, 8), "frame files": (frames_folder, 8),
    "video file": (video_file, 4), "annotations.npz": (annotations, 6),
    "badja.npz": (badja, 6), "TAP-Vid pickle": (tapvid_pickle, 8),
    "--set / with_fields": (settings, 8), "environment": (environment, 6),
    "--threads / --jobs": (resources, 4), "ompp.track arguments": (api_arguments, 3),
    "work folder files": (scene_files, 1), "checkpoint": (checkpoint, 4),
    "ompp track flags (a process each)": (cli_flags, 1),
}
"""name -> (target, weight): a fuzz run of N examples gives each its share of N."""

NEEDS_CACHE = {scene_files}
"""Targets that take a third argument: a folder kept for the whole run."""


def run(name: str, examples: int, seed: int, root: Path,
        record: Callable[[str, Outcome], None]) -> None:
    """``examples`` hypothesis examples of target ``name`` (generation only, no example
    database), each in a fresh folder under ``root``; ``record(name, outcome)`` for each.
    A ``record`` that raises fails the example, and hypothesis then shrinks it."""
    import tempfile

    from hypothesis import HealthCheck, Phase, given
    from hypothesis import seed as with_seed
    from hypothesis import settings as hyp_settings
    target, _ = TARGETS[name]
    cache = root / "cache"
    cache.mkdir(parents=True, exist_ok=True)

    @with_seed(seed)
    @hyp_settings(max_examples=examples, database=None, deadline=None,
                  phases=[Phase.generate, Phase.shrink],
                  suppress_health_check=list(HealthCheck))
    @given(st.data())
    def body(data):
        tmp = Path(tempfile.mkdtemp(dir=root))
        try:
            out = target(data, tmp, cache) if target in NEEDS_CACHE else target(data, tmp)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        record(name, out)
    body()
