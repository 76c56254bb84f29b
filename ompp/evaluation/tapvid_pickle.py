"""The official TAP-Vid files (DAVIS, RGB-Stacking, Kinetics pickles), read as ompp's dataset
folders so that ``ompp eval`` scores them exactly as it scores ``tapvid_davis_32f``.

A TAP-Vid pickle holds a dict (DAVIS: video name -> video) or a list (RGB-Stacking,
Kinetics) of videos, each a dict with
- ``video``: (T, H, W, 3) uint8 RGB, or (Kinetics) a list of T JPEG-encoded frames;
- ``points``: (N, T, 2) float in [0, 1], x then y, as a share of the frame's width/height;
- ``occluded``: (N, T) bool, True where the point is not visible.

The benchmark resizes every video to 256x256 and scores there (``TAPVID_SIZE``); the
points' [0, 1] coordinates become ompp's pixels (x, y), top-left pixel centre at (0, 0), by
``x * width - 0.5``, the same shift for queries, truth and predictions, so distances, and
the metrics, are those of the benchmark.

Pickles can run code when read; this reader accepts only numpy arrays and plain Python
containers (``SafeUnpickler``), and says which other object a file asks for.
"""

from __future__ import annotations

import io
import pickle
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ompp.common.checks import existing_path, real_array
from ompp.common.errors import OmppInputError

TAPVID_SIZE = 256
"""Side of the square frames the TAP-Vid benchmark tracks and scores on."""

_ALLOWED = {
    ("numpy", "ndarray"), ("numpy", "dtype"),
    ("numpy.core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"), ("numpy._core.multiarray", "scalar"),
    ("numpy.core.numeric", "_frombuffer"), ("numpy._core.numeric", "_frombuffer"),
    ("builtins", "bytearray"), ("collections", "OrderedDict"),
}


class SafeUnpickler(pickle.Unpickler):
    """An unpickler that builds numpy arrays and Python containers and nothing else."""

    def find_class(self, module: str, name: str):
        if (module, name) in _ALLOWED:
            return super().find_class(module, name)
        raise OmppInputError(f"the pickle asks for {module}.{name}; a TAP-Vid file holds only "
                             "numpy arrays in dicts and lists, so it is not read")


@dataclass(frozen=True)
class TapVidVideo:
    name: str
    frames: np.ndarray    # (T, H, W, 3) uint8 RGB
    points: np.ndarray    # (N, T, 2) float64, [0, 1] x, y
    occluded: np.ndarray  # (N, T) bool


def is_tapvid_pickle(path: str | Path) -> bool:
    p = Path(path)
    return p.is_file() and p.suffix.lower() in (".pkl", ".pickle")


def _decode(data: bytes) -> np.ndarray | None:
    try:
        return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    except cv2.error:   # OpenCV asserts on some malformed buffers instead of failing
        return None


def _frames(video, where: str) -> np.ndarray:
    if isinstance(video, (list, tuple)) and video and isinstance(video[0], (bytes, bytearray)):
        decoded = [_decode(b) for b in video]
        if any(f is None for f in decoded):
            raise OmppInputError(f"{where}: a JPEG frame in 'video' does not decode")
        video = np.stack([cv2.cvtColor(f, cv2.COLOR_BGR2RGB) for f in decoded])
    video = np.asarray(video)
    if video.ndim != 4 or video.shape[-1] != 3 or video.dtype != np.uint8:
        raise OmppInputError(f"{where}: 'video' expected (T, H, W, 3) uint8 or a list of JPEG "
                             f"frames, found {video.shape} {video.dtype}")
    return video


def _video(name: str, entry, where: str) -> TapVidVideo:
    if not isinstance(entry, dict) or not {"video", "points", "occluded"} <= set(entry):
        found = sorted(entry) if isinstance(entry, dict) else type(entry).__name__
        raise OmppInputError(f"{where}: expected a dict with 'video', 'points' and "
                             f"'occluded', found {found}")
    frames = _frames(entry["video"], where)
    points = real_array(entry["points"], f"{where}: 'points'")
    occluded = np.asarray(entry["occluded"]).astype(bool)
    t = frames.shape[0]
    if points.ndim != 3 or points.shape[1:] != (t, 2):
        raise OmppInputError(f"{where}: 'points' expected (N, {t}, 2) for {t} frames, found "
                             f"{points.shape}")
    if occluded.shape != points.shape[:2]:
        raise OmppInputError(f"{where}: 'occluded' expected {points.shape[:2]}, found "
                             f"{occluded.shape}")
    vis = ~occluded
    if vis.any() and not np.isfinite(points[vis]).all():
        raise OmppInputError(f"{where}: visible points must be finite")
    if vis.any() and (points[vis].min() < -0.01 or points[vis].max() > 1.01):
        raise OmppInputError(f"{where}: visible 'points' expected in [0, 1] (shares of the "
                             f"frame), found {points[vis].min():.3g} .. {points[vis].max():.3g}")
    return TapVidVideo(name, frames, points, occluded)


def read_tapvid_pickle(path: str | Path) -> list[TapVidVideo]:
    """The videos of an official TAP-Vid pickle, in file order (names: the DAVIS keys, or
    ``<file stem>_0000``, ... for a list)."""
    p = existing_path(path, "TAP-Vid file", "file")
    try:
        with open(p, "rb") as f:
            data = SafeUnpickler(io.BufferedReader(f)).load()
    except OmppInputError:
        raise
    except Exception as e:  # a truncated or foreign file fails in many ways
        raise OmppInputError(f"{str(p)!r} is not a readable TAP-Vid pickle: "
                             f"{type(e).__name__}: {e}") from e
    if isinstance(data, dict):
        items = [(str(k), v) for k, v in data.items()]
    elif isinstance(data, (list, tuple)):
        items = [(f"{p.stem}_{i:04d}", v) for i, v in enumerate(data)]
    else:
        raise OmppInputError(f"{str(p)!r}: expected a dict or list of videos, found "
                             f"{type(data).__name__}")
    if not items:
        raise OmppInputError(f"{str(p)!r} holds no video")
    return [_video(name, v, f"{p.name}[{name!r}]") for name, v in items]


def to_pixels(points01: np.ndarray, width: int, height: int) -> np.ndarray:
    """(..., 2) TAP-Vid [0, 1] (x, y) -> ompp pixels (x, y), top-left pixel centre (0, 0)."""
    return points01 * np.array([width, height], np.float64) - 0.5


def unpack(path: str | Path, dest: str | Path, size: int | None = TAPVID_SIZE) -> Path:
    """Write each video of the pickle ``path`` as an ompp dataset folder under ``dest``
    (``<name>/frames/00000.png ..`` and ``annotations.npz``), resized to ``size`` x
    ``size`` (None: as stored). Returns ``dest``. A folder already written for the same
    file (same size and modification time) and size is kept."""
    from ompp.common.outputs import atomic_output, write_text
    p, dest = Path(path), Path(dest)
    stamp = f"{p.resolve()} {p.stat().st_size} {p.stat().st_mtime_ns} {size}"
    done = dest / "unpacked.txt"
    if done.is_file() and done.read_text() == stamp:
        return dest
    for v in read_tapvid_pickle(p):
        frames = v.frames
        if size is not None and frames.shape[1:3] != (size, size):
            frames = np.stack([cv2.resize(f, (size, size), interpolation=cv2.INTER_AREA)
                               for f in frames])
        h, w = frames.shape[1:3]
        folder = dest / v.name / "frames"
        folder.mkdir(parents=True, exist_ok=True)
        for t, f in enumerate(frames):
            ok, png = cv2.imencode(".png", cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
            with atomic_output(folder / f"{t:05d}.png") as tmp:
                tmp.write_bytes(png.tobytes())
        pts = np.where(v.occluded[..., None], 0.0, to_pixels(v.points, w, h))
        with atomic_output(dest / v.name / "annotations.npz") as tmp:
            with open(tmp, "wb") as f:
                np.savez(f, points=pts.astype(np.float32), occluded=v.occluded,
                         height=h, width=w)
    write_text(done, stamp)
    return dest
