"""Reading a video file or a folder of frames, with an optional resize."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ompp.errors import OmppInputError

VIDEO_SUFFIXES = {".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v"}
FRAME_SUFFIXES = {".jpg", ".jpeg", ".png", ".bmp"}


def existing_input(path: str | Path) -> Path:
    """``path`` as a Path, or OmppInputError when nothing is there."""
    p = Path(path)
    if not p.exists():
        raise OmppInputError(f"input {str(p)!r} does not exist: expected a video file or a "
                             "folder of frames")
    return p


def read_video(path: str | Path) -> np.ndarray:
    """All frames of a video file or frame folder as (T, H, W, 3) uint8 RGB.

    Raises OmppInputError naming the problem: missing path, unreadable file, empty folder,
    frames of different sizes, fewer than 2 frames.
    """
    p = existing_input(path)
    frames = _read_folder(p) if p.is_dir() else _read_file(p)
    if len(frames) < 2:
        raise OmppInputError(f"input {str(p)!r} has {len(frames)} frame(s): tracking needs at "
                             "least 2")
    shapes = {f.shape for f in frames}
    if len(shapes) > 1:
        raise OmppInputError(f"frames of {str(p)!r} differ in size: found {sorted(shapes)}")
    return np.stack(frames)


def _read_folder(p: Path) -> list[np.ndarray]:
    files = sorted(f for f in p.iterdir() if f.suffix.lower() in FRAME_SUFFIXES)
    if not files:
        raise OmppInputError(f"folder {str(p)!r} holds no frames: expected files ending in "
                             f"{sorted(FRAME_SUFFIXES)}")
    out = []
    for f in files:
        img = cv2.imread(str(f), cv2.IMREAD_COLOR)
        if img is None:
            raise OmppInputError(f"frame {str(f)!r} could not be read as an image")
        out.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
    return out


def _read_file(p: Path) -> list[np.ndarray]:
    if p.suffix.lower() not in VIDEO_SUFFIXES:
        raise OmppInputError(f"input {str(p)!r} is not a video: expected a folder of frames or "
                             f"a file ending in {sorted(VIDEO_SUFFIXES)}")
    cap = cv2.VideoCapture(str(p))
    out = []
    try:
        while cap.isOpened():
            ok, img = cap.read()
            if not ok:
                break
            out.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
    finally:
        cap.release()
    if not out:
        raise OmppInputError(f"video {str(p)!r} could not be read: no frame decoded")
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


def write_video(path: str | Path, frames: np.ndarray, fps: float = 10.0) -> None:
    """Write (T, H, W, 3) uint8 RGB frames as an mp4 (mp4v codec)."""
    t, h, w, _ = frames.shape
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not writer.isOpened():
        raise OmppInputError(f"cannot write video {str(path)!r}")
    try:
        for f in frames:
            writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    finally:
        writer.release()
