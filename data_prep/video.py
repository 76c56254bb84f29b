"""Reading a video file or a folder of frames, with an optional resize."""

from __future__ import annotations

import contextlib
import re
import warnings
from pathlib import Path

import cv2
import numpy as np

from data_prep.decoding import DecoderLog, DecoderWarning, summary
from ompp.common.checks import existing_path, frame_count
from ompp.common.errors import OmppInputError

VIDEO_SUFFIXES = {".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v"}
FRAME_SUFFIXES = {".jpg", ".jpeg", ".png", ".bmp"}


def existing_input(path: str | Path) -> Path:
    """``path`` as a Path, or OmppInputError when nothing is there."""
    return existing_path(path, "input", expected="a video file or a folder of frames")


def read_video(path: str | Path) -> np.ndarray:
    """All frames of a video file or frame folder as (T, H, W, 3) uint8 RGB.

    Raises OmppInputError naming the problem: missing path, unreadable file, empty folder,
    frames of different sizes, fewer than 2 frames.
    """
    p = existing_input(path)
    frames = _read_folder(p) if p.is_dir() else _read_file(p)
    frame_count(len(frames), f"input {str(p)!r}")
    shapes = {f.shape for f in frames}
    if len(shapes) > 1:
        raise OmppInputError(f"frames of {str(p)!r} differ in size: found {sorted(shapes)}")
    return np.stack(frames)


def _natural_key(name: str) -> tuple[str, tuple[int, ...]]:
    """(name with each run of digits as '#', the runs as numbers): frame_2 before frame_10."""
    return re.sub(r"\d+", "#", name), tuple(int(d) for d in re.findall(r"\d+", name))


def list_frames(folder: str | Path) -> list[Path]:
    """The frame files of a folder in time order: by the numbers in their names (natural
    order, so ``frame_2`` comes before ``frame_10``), other files ignored.

    Raises OmppInputError when there is no frame, or when the names give no unambiguous
    order: names that differ other than in their numbers (``left_1``, ``right_1``: two
    streams?) or numbers that tie (``1.png`` and ``01.png``)."""
    p = Path(folder)
    files = [f for f in p.iterdir() if f.is_file() and f.suffix.lower() in FRAME_SUFFIXES]
    if not files:
        raise OmppInputError(f"folder {str(p)!r} holds no frames: expected files ending in "
                             f"{sorted(FRAME_SUFFIXES)}")
    keys = {f: _natural_key(f.stem) for f in files}
    by_pattern: dict[str, Path] = {}
    for f, (pattern, _) in keys.items():
        by_pattern.setdefault(pattern, f)
    if len(by_pattern) > 1:
        a, b = sorted(by_pattern.values())[:2]
        raise OmppInputError(f"frames of {str(p)!r} are named in more than one pattern "
                             f"({a.name!r}, {b.name!r}): expected one name with a frame "
                             "number, e.g. frame_1.jpg ... frame_12.jpg")
    seen: dict[tuple[int, ...], Path] = {}
    for f, (_, numbers) in keys.items():
        if numbers in seen:
            raise OmppInputError(f"frames {seen[numbers].name!r} and {f.name!r} of {str(p)!r} "
                                 "carry the same frame number: their order is ambiguous")
        seen[numbers] = f
    return sorted(files, key=lambda f: keys[f][1])


def _complete(data: bytes, suffix: str) -> bool:
    """Whether an encoded image ends as its format requires: decoders fill a truncated
    JPEG with grey and only warn, so a cut-off file would be fitted as if it were whole."""
    if suffix in (".jpg", ".jpeg"):
        # the end-of-image marker after the last start-of-scan (an EXIF thumbnail has its
        # own, earlier one; 0xFF in scan data is always stuffed, so FFD9 cannot occur there)
        sos = data.rfind(b"\xff\xda")
        return sos >= 0 and data.find(b"\xff\xd9", sos) >= 0
    if suffix == ".png":
        return b"IEND" in data[-12:]
    if suffix == ".bmp":
        return len(data) >= 6 and int.from_bytes(data[2:6], "little") <= len(data)
    return True


def read_frame(path: str | Path, log: DecoderLog | None = None) -> np.ndarray:
    """One frame file as (H, W, 3) uint8 RGB; OmppInputError when it does not decode whole:
    cut short, or damaged by the decoder's own report (``data_prep.decoding``; ``log``: a
    capture already open, as ``_read_folder`` keeps one for all frames)."""
    f = Path(path)
    data = f.read_bytes()
    if not _complete(data, f.suffix.lower()):
        raise OmppInputError(f"frame {str(f)!r} is truncated or damaged ({len(data)} bytes, "
                             f"no end-of-image marker): expected a complete "
                             f"{f.suffix.lstrip('.').upper()} file")
    with contextlib.ExitStack() as stack:
        log = log or stack.enter_context(DecoderLog())
        log.take()
        try:
            img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        except cv2.error:   # OpenCV asserts on some malformed buffers instead of failing
            img = None
        report = log.take()
    if img is None:
        raise OmppInputError(f"frame {str(f)!r} could not be read as an image")
    if report:
        raise OmppInputError(f"frame {str(f)!r} is damaged: its decoder reported "
                             f"{report.splitlines()[0][:100]!r} and filled the damage in; "
                             "expected an intact image (export or copy the frame again)")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def probe_video(source: str | Path | np.ndarray) -> tuple[int, int, int]:
    """(frames, width, height) of a video file, frame folder or (T, H, W, 3) array, cheaply
    where it can be (a folder: its file count and first frame), so that queries can be
    checked before minutes of preparation."""
    if isinstance(source, np.ndarray):
        if source.ndim != 4 or source.shape[-1] != 3:
            raise OmppInputError(f"video array: expected shape (T, H, W, 3), found "
                                 f"{source.shape}")
        frame_count(source.shape[0], f"video array of shape {source.shape}")
        return source.shape[0], source.shape[2], source.shape[1]
    p = existing_input(source)
    if p.is_dir():
        files = list_frames(p)
        h, w = read_frame(files[0]).shape[:2]
        return len(files), w, h
    frames = read_video(p)   # a container's frame count is a hint, not a fact
    return frames.shape[0], frames.shape[2], frames.shape[1]


def _read_folder(p: Path) -> list[np.ndarray]:
    files = list_frames(p)
    with DecoderLog() as log:
        return [read_frame(f, log) for f in files]


FRAME_COUNT_SLACK = 2
"""Frames a container's count may exceed the decoded ones by (or 1% of them) before the
file counts as cut short: counts estimated from a stream's duration can be off by one."""


def _read_file(p: Path) -> list[np.ndarray]:
    if p.suffix.lower() not in VIDEO_SUFFIXES:
        raise OmppInputError(f"input {str(p)!r} is not a video: expected a folder of frames or "
                             f"a file ending in {sorted(VIDEO_SUFFIXES)}")
    out = []
    reports: dict[int, str] = {}
    with DecoderLog() as log:
        cap = cv2.VideoCapture(str(p))
        try:
            log.take()   # what opening the container said is not a frame's damage
            stated = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
            while cap.isOpened():
                ok, img = cap.read()
                said = log.take()
                if not ok:
                    break
                if said:
                    reports[len(out)] = said
                out.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
        finally:
            cap.release()
    if reports:
        # a video is many frames: a few damaged ones are said, not refused
        warnings.warn(DecoderWarning(
            f"video {str(p)!r}: the decoder reported damage in {summary(reports)} of "
            f"{len(out)}; those frames are used as decoded (re-encode the video to repair "
            "it, or cut those frames)"), stacklevel=2)
    if not out:
        raise OmppInputError(f"video {str(p)!r} could not be read: no frame decoded (a file "
                             "cut short or damaged, or not a video)")
    if len(out) < stated - max(FRAME_COUNT_SLACK, round(0.01 * stated)):
        raise OmppInputError(
            f"video {str(p)!r}: its container says {stated} frames, but only {len(out)} "
            "decode (a file cut short or damaged): download or copy it again, or re-encode "
            f"the frames that decode (ffmpeg -i {p.name} -c:v libx264 fixed.mp4)")
    return out


def working_size(width: int, height: int, max_side: int | None) -> tuple[int, int]:
    """(width, height) after shrinking so the longer side is at most ``max_side``."""
    if max_side is None or max(width, height) <= max_side:
        return width, height
    s = max_side / max(width, height)
    return max(2, round(width * s)), max(2, round(height * s))


def resize_frames(frames: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(T, H, W, 3) -> (T, h, w, 3) with size = (w, h); area interpolation when shrinking."""
    w, h = size
    if (frames.shape[2], frames.shape[1]) == (w, h):
        return frames
    return np.stack([cv2.resize(f, (w, h), interpolation=cv2.INTER_AREA) for f in frames])


DEFAULT_FPS = 24.0
"""Frame rate of a frame folder or an array, which carry none (DAVIS is filmed at 24)."""


def video_fps(source) -> float:
    """The frame rate of a video file as its container states it; ``DEFAULT_FPS`` for a
    frame folder, an array, or a file that states none."""
    if isinstance(source, (str, Path)) and Path(source).is_file():
        cap = cv2.VideoCapture(str(source))
        try:
            fps = cap.get(cv2.CAP_PROP_FPS)
        finally:
            cap.release()
        if fps and np.isfinite(fps) and 0 < fps <= 1000:
            return float(fps)
    return DEFAULT_FPS


def write_video(path: str | Path, frames: np.ndarray, fps: float = DEFAULT_FPS) -> None:
    """Write (T, H, W, 3) uint8 RGB frames as an H.264 mp4 (yuv420p, the index at the front)
    that browsers, notebooks and players open, through imageio-ffmpeg's bundled ffmpeg.
    An odd width or height is padded by one black pixel, as yuv420p needs even sizes."""
    import imageio_ffmpeg
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8 or not len(frames):
        raise OmppInputError(f"video frames: expected (T>0, H, W, 3) uint8, found "
                             f"{frames.shape} {frames.dtype}")
    t, h, w, _ = frames.shape
    ph, pw = h + h % 2, w + w % 2
    writer = imageio_ffmpeg.write_frames(
        str(path), (pw, ph), fps=float(fps), codec="libx264", pix_fmt_in="rgb24",
        pix_fmt_out="yuv420p", quality=None, bitrate=None, macro_block_size=1,
        ffmpeg_log_level="error", output_params=["-crf", "20", "-movflags", "+faststart"])
    try:
        writer.send(None)
        for f in frames:
            if (ph, pw) != (h, w):
                f = np.pad(f, ((0, ph - h), (0, pw - w), (0, 0)))
            writer.send(np.ascontiguousarray(f))
    except (OSError, RuntimeError) as e:
        raise OmppInputError(f"cannot write video {str(path)!r}: {e}") from None
    finally:
        writer.close()


def as_video(video) -> str | Path | np.ndarray:
    """A path (video file or frame folder) as it is; an array or torch tensor as (T, H, W, 3)
    uint8. Tensors and arrays may be channel-first (T, 3, H, W) and may carry a leading
    batch of one (CoTracker's (1, T, 3, H, W)); floats are read as 0-255 (CoTracker's
    convention), or as 0-1 when none exceeds 1."""
    if isinstance(video, (str, Path)):
        return video
    if type(video).__module__.startswith("torch"):
        video = video.detach().cpu().numpy()
    a = np.asarray(video)
    if a.ndim == 5 and a.shape[0] == 1:
        a = a[0]
    if a.ndim == 4 and a.shape[1] == 3 and a.shape[-1] != 3:
        a = a.transpose(0, 2, 3, 1)
    if a.ndim != 4 or a.shape[-1] != 3:
        raise OmppInputError(f"video: expected a path or frames (T, H, W, 3) / (T, 3, H, W), "
                             f"found shape {a.shape}")
    frame_count(a.shape[0], f"video array of shape {a.shape}")
    if a.dtype == np.uint8:
        return a
    if not np.issubdtype(a.dtype, np.number) or a.dtype == bool:
        raise OmppInputError(f"video: expected uint8 or float frames, found {a.dtype}")
    f = a.astype(np.float64)
    if not np.isfinite(f).all() or f.min() < 0 or f.max() > 255:
        raise OmppInputError(f"video: expected values in [0, 255], found [{np.nanmin(f):g}, "
                             f"{np.nanmax(f):g}]" + ("" if np.isfinite(f).all() else
                                                     " and non-finite values"))
    if f.max() <= 1:
        f = f * 255
    return np.round(f).astype(np.uint8)
