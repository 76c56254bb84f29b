"""The annotated data sets: where they are (``data_root``), one annotated video
(``load_annotated``), the videos of a folder (``list_videos``) and TAP-Vid's query
protocols (``sample_queries``).

A dataset folder holds one folder per video with ``frames/`` and ``annotations.npz``
(``points`` (N, T, 2) x, y in frame pixels; ``occluded`` (N, T); ``height``, ``width``), or
``badja.npz`` (joint tracks of long videos, ``ompp.evaluation.badja``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from data_prep.synthetic import make_video
from data_prep.teaching_scene import TeachingSpec
from data_prep.video import probe_video
from ompp.common.checks import existing_path
from ompp.common.errors import OmppInputError
from ompp.evaluation.badja import is_joint_video
from ompp.evaluation.metrics import first_queries, strided_queries

DATA_ENV = "OMPP_DATA"


DEFAULT_DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
"""Where the data sets are looked for when ``$OMPP_DATA`` is not set: ``shared/data`` beside
the repository's folder (``../shared/data`` from its root), the layout of the development
machine and CI. Nothing is read from there unless a caller asks for ``data_root()``."""


def user_data() -> Path:
    """The user's cache folder for data sets (``ompp data`` puts them there when
    ``$OMPP_DATA`` is not set): ``$XDG_CACHE_HOME/ompp/data``, else ``~/.cache/ompp/data``."""
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "ompp" / "data"


def _data_env(value: str) -> Path:
    """``$OMPP_DATA`` as a folder: it may not exist yet (``ompp data`` makes it), but it may
    not be a file."""
    p = Path(value).expanduser()
    if p.exists() and not p.is_dir():
        raise OmppInputError(f"environment variable {DATA_ENV}: expected a folder for the data "
                             f"sets, found the file {str(p)!r}")
    return p


def data_root() -> Path:
    """The folder holding the data sets (``tapvid_davis_32f``, ``badja_dev``,
    ``tapvid_davis``, ...): ``$OMPP_DATA`` when set, else ``DEFAULT_DATA`` where it exists
    (the development layout), else ``user_data()``."""
    env = os.environ.get(DATA_ENV, "").strip()
    if env:
        return _data_env(env)
    return DEFAULT_DATA if DEFAULT_DATA.is_dir() else user_data()


@dataclass(frozen=True)
class Annotated:
    name: str
    frames_dir: Path
    points: np.ndarray
    occluded: np.ndarray
    width: int
    height: int

    def first(self, n: int | None) -> "Annotated":
        """The annotations of the first ``n`` frames (None, or ``n`` past the last
        annotated frame: all of them), for a fit of only the video's first ``n`` frames."""
        if n is None or n >= self.points.shape[1]:
            return self
        return dataclasses.replace(self, points=self.points[:, :n],
                                   occluded=self.occluded[:, :n])


def load_annotated(folder: str | Path, truth: str | Path | None = None) -> Annotated:
    """The video in ``folder`` with its ``annotations.npz``, or (``truth``) with the
    annotations of the clip of the same name in the folder ``truth``: a longer video scored
    on the annotated first frames (``../shared/data/davis_full`` against
    ``tapvid_davis_32f``)."""
    folder = Path(folder)
    ann = (Path(truth) / folder.name if truth is not None else folder) / "annotations.npz"
    if not ann.exists() or not (folder / "frames").is_dir():
        raise OmppInputError(f"{str(folder)!r} is not an annotated video: expected frames/ and "
                             f"{str(ann)!r}")
    try:
        with np.load(ann) as z:
            video = Annotated(folder.name, folder / "frames", z["points"].astype(np.float64),
                              z["occluded"].astype(bool), int(z["width"]), int(z["height"]))
    except Exception as e:  # noqa: BLE001 - a damaged .npz raises many kinds
        raise OmppInputError(f"annotations {str(ann)!r} do not load ({type(e).__name__}: "
                             f"{str(e)[:80]}): expected an .npz with points (N, T, 2), "
                             "occluded (N, T), width and height") from None
    n, t = video.occluded.shape if video.occluded.ndim == 2 else (-1, -1)
    if video.points.shape != (n, t, 2):
        raise OmppInputError(f"annotations {str(ann)!r}: expected points (N, T, 2) and "
                             f"occluded (N, T), found {video.points.shape} and "
                             f"{video.occluded.shape}")
    frames, w, h = probe_video(video.frames_dir)
    if (w, h) != (video.width, video.height):
        # scoring thresholds are in pixels of (width, height): a wrong size scales them
        raise OmppInputError(f"annotations {str(ann)!r} say the frames are "
                             f"{video.width}x{video.height}, but the frames in "
                             f"{str(video.frames_dir)!r} are {w}x{h}")
    if frames < t:
        raise OmppInputError(f"annotations {str(ann)!r} cover {t} frames, but "
                             f"{str(video.frames_dir)!r} holds {frames}")
    return video


def list_videos(dataset: str | Path, truth: str | Path | None = None) -> list[Path]:
    """The video folders of ``dataset``: those with ``annotations.npz`` or ``badja.npz``,
    or (``truth``) those with frames whose name has annotations in ``truth``."""
    d = existing_path(dataset, "dataset folder", "folder")
    if truth is not None:
        existing_path(truth, "truth folder", "folder")

    def scored(p: Path) -> bool:
        if truth is not None:
            return (p / "frames").is_dir() and (Path(truth) / p.name / "annotations.npz").exists()
        return (p / "annotations.npz").exists() or is_joint_video(p)

    vids = sorted(p for p in d.iterdir() if scored(p))
    if not vids:
        raise OmppInputError(f"dataset folder {str(d)!r} holds no video folder with "
                             + ("annotations in the truth folder" if truth is not None else
                                "annotations.npz or badja.npz"))
    return vids


QUERY_MODES = ("strided", "first")
"""TAP-Vid's query protocols: every visible point every 5 frames, or each where it first
appears."""


def sample_queries(video: Annotated, mode: str):
    if mode == "strided":
        return strided_queries(video.points, video.occluded)
    if mode == "first":
        return first_queries(video.points, video.occluded)
    raise OmppInputError(f"unknown query mode {mode!r}: expected 'first' or 'strided'")


DEV_CLIPS = "tapvid_davis_32f"
"""The development clips' folder under ``data_root()`` that the notebooks read."""

EXAMPLE_SPEC = TeachingSpec(width=320, height=240, n_frames=32, n_tracks=300, seed=0)
"""The synthetic stand-in for a real clip: the teaching scene (``data_prep.teaching_scene``),
32 frames of a panning camera with a pillar that hides a walker and shows it again, a
crossing square, a fast dart, a flat band and a band of repeated texture; every point's
position, visibility and depth known."""

SPEC_FILE = "teaching_spec.json"
"""In a synthetic stand-in's folder: the spec it was drawn from, so that a folder left by an
older version of the scene is drawn again rather than reused."""


_ANNOUNCED: set[Path] = set()
"""Synthetic stand-ins already announced in this process: the line is said once per clip."""


def example_spec(name: str) -> TeachingSpec:
    """The teaching scene's spec that stands in for the clip ``name`` (``example_clip``):
    ``EXAMPLE_SPEC`` with a seed taken from the name."""
    return dataclasses.replace(EXAMPLE_SPEC, seed=zlib.crc32(name.encode()) % 10_000)


def example_clip(name: str, out: str | Path, log: Callable[[str], None] = print) -> Path:
    """The folder of the annotated clip ``name`` (``data_root()/tapvid_davis_32f/name``), or,
    where it is absent, of the teaching scene (a synthetic video with exact ground truth)
    written under ``out`` as ``teaching-scene-<seed>`` (``example_spec``: the same video for
    the same name), after one line saying where real clips come from. Notebooks call it, so
    they run on a fresh clone."""
    real = data_root() / DEV_CLIPS / name
    if (real / "annotations.npz").is_file() and (real / "frames").is_dir():
        return real
    spec = example_spec(name)
    folder = Path(out) / f"teaching-scene-{spec.seed}"
    if folder not in _ANNOUNCED:
        _ANNOUNCED.add(folder)
        log(f"no clip {name!r} in {data_root() / DEV_CLIPS} (set {DATA_ENV} to the folder "
            f"that holds {DEV_CLIPS}/, or fetch the TAP-Vid benchmark with `ompp data "
            f"tapvid-davis`): using the teaching scene, a synthetic video with exact ground "
            f"truth, {folder}")
    if not ((folder / "annotations.npz").is_file() and teaching_spec_of(folder) == spec):
        if (folder / "frames").is_dir():
            for old in (folder / "frames").iterdir():
                old.unlink()
        make_video(spec).save(folder)
        (folder / SPEC_FILE).write_text(json.dumps(dataclasses.asdict(spec)))
    return folder


def teaching_spec_of(folder: str | Path) -> TeachingSpec | None:
    """The spec of the teaching scene that ``example_clip`` wrote in ``folder`` (or the
    folder of its frames), so a notebook can score against its exact motion; None for a
    real clip or a folder written by another version of the scene."""
    folder = Path(folder)
    for f in (folder, folder.parent):
        try:
            return TeachingSpec(**json.loads((f / SPEC_FILE).read_text()))
        except (OSError, ValueError, TypeError):
            continue
    return None


def example_dataset(out: str | Path, names: tuple[str, ...] = ("blackswan", "dogs-jump"),
                    log: Callable[[str], None] = print) -> Path:
    """``data_root()/tapvid_davis_32f`` where it exists, else a folder under ``out`` holding
    a synthetic video for each of ``names`` (``example_clip``)."""
    real = data_root() / DEV_CLIPS
    if real.is_dir():
        return real
    for name in names:
        example_clip(name, out, log)
    return Path(out)
