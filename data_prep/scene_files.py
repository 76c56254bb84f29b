"""The scene folder's contract: its file names, how each file is written (atomically) and
how flows are stored (int16 in 1/16 px, masks bit-packed). ``data_prep.prepare`` and its
stages write through these; ``data_prep.scene.Scene`` reads through them.

Layout (also in data_prep/README.md)::

    scene/
      stages.json            fingerprint of the settings each finished stage was made with
      meta.json              frame count, working and input size, the frame pairs
      frames.npy             (T, H, W, 3) uint8 RGB at the working size
      flows/I_J*.npy         consecutive frames only: (H, W, 2) int16 flow in 1/16 px and
                             its bit-packed consistent (and reliable) masks
      pools/I_J.npy          (K, 4) int16 correspondence pool of every frame pair (x, y, dx,
                             dy), see data_prep/correspondences.py; pools/index.json
      counts.npy             (T, H, W) uint8, partners with a consistent flow per pixel
      features/NNNNN.npy     (h, w, C) float16 dense feature map per frame (DINOv2 or dense
                             SIFT), for the long-term matches and the flow appearance checks
      depth.npy              (T, H, W) float16 depth prior
      depth_valid.npy        (T, H, W) bool depth validity (learned depth only)
      matches.npz            long-term matches (data_prep.matches.Matches)

In the flow stage's files::

    flows/I_J.npy          (H, W, 2) int16 flow of consecutive frames, in 1/16 px
    flows/I_J.mask.npy     (H, ceil(W/8)) uint8 bit-packed consistent mask (np.packbits)
    flows/I_J.reliable.npy bit-packed "occluded but reliable" mask (reliable_max_gap > 0)
    pools/I_J.npy          (K, 4) int16 rows x, y, dx, dy (flow in 1/16 px); the rows of
                           consistent pixels first, then occluded-but-reliable ones
    pools/index.json       {"I_J": [rows, consistent rows, valid pixels]}
    counts.npy             (T, H, W) uint8 partners with a consistent correspondence
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ompp.common.errors import failed_write

STAGES = "stages.json"
"""Fingerprint of the settings each finished stage was made with."""
META = "meta.json"
FRAMES = "frames.npy"
FLOWS = "flows"
POOLS = "pools"
POOL_INDEX = "pools/index.json"
POOL_SETTINGS = "pools/settings.txt"
COUNTS = "counts.npy"
FEATURES = "features"
DEPTH = "depth.npy"
DEPTH_VALID = "depth_valid.npy"
MATCHES = "matches.npz"

STAGE_FILES = {"frames": (FRAMES, META),
               "features": (f"{FEATURES}/*.npy",),
               "flow": (META, POOL_INDEX, f"{POOLS}/*.npy", f"{FLOWS}/*.npy", COUNTS),
               "depth": (DEPTH, DEPTH_VALID + "?"),
               "matches": (MATCHES,)}
"""The files each stage makes (a glob for many; ``?``: only some settings make it), which
``data_prep.prepare`` checks before it trusts a finished stage."""


FLOW_UNITS = 16
"""Stored flows are int16 in 1/16 pixel: +-2047 px at a rounding error under 0.04 px."""

def quantise_flow(flow: np.ndarray) -> np.ndarray:
    """(..., 2) float flow in pixels -> int16 in 1/16 px (clipped to the int16 range)."""
    return np.clip(np.round(np.asarray(flow, np.float32) * FLOW_UNITS), -32767,
                   32767).astype(np.int16)


def dequantise_flow(q: np.ndarray) -> np.ndarray:
    """int16 in 1/16 px -> float32 pixels."""
    return np.asarray(q, np.float32) / FLOW_UNITS


def pair_name(i: int, j: int) -> str:
    return f"{i:05d}_{j:05d}"


def pair_file(folder: Path, i: int, j: int, suffix: str) -> Path:
    """The file of frame pair (i, j) in ``folder``: ``00003_00004.mask.npy`` for (3, 4)."""
    return folder / f"{pair_name(i, j)}{suffix}"


def frame_file(folder: Path, i: int, suffix: str) -> Path:
    """The file of frame i in ``folder``: ``00012.json`` for i = 12 and suffix ``.json``."""
    return folder / f"{i:05d}{suffix}"


def write_atomic(path: Path, write) -> None:
    """``write(tmp)`` into a temporary file beside ``path`` (same suffix), then renamed onto
    it: a crash never leaves a half-written file, a failed write (a full disk) leaves no
    temporary file, and a ``path`` hard-linked into another folder (a scene reused by
    ``budget_curve.py --scenes``) is replaced, not written through."""
    tmp = path.with_name(path.name + ".tmp" + path.suffix)
    try:
        write(tmp)
        tmp.replace(path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise failed_write(e, path) from e
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def save_atomic(path: Path, arr: np.ndarray) -> None:
    """np.save through a temporary file (``write_atomic``)."""
    write_atomic(path, lambda tmp: np.save(tmp, arr))


def save_json_atomic(path: Path, obj) -> None:
    """``obj`` as JSON through a temporary file: a kill mid-write leaves the old file or
    the new one, never half of one."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(json.dumps(obj, indent=1))
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@dataclass(frozen=True)
class Pool:
    """Trusted correspondences of one frame pair: rows (K, 4) int16 x, y, dx, dy (flow in
    1/16 px), the first ``n_consistent`` from cycle-consistent (or chained) flow, the rest
    "occluded but reliable" (position only, no depth)."""

    rows: np.ndarray
    n_consistent: int

    def __len__(self) -> int:
        return len(self.rows)

    def xy(self, idx=slice(None)) -> np.ndarray:
        """(k, 2) float32 source pixels (x, y)."""
        return np.asarray(self.rows[idx, :2], np.float32)

    def flow(self, idx=slice(None)) -> np.ndarray:
        """(k, 2) float32 flow (dx, dy) in pixels."""
        return dequantise_flow(self.rows[idx, 2:])

    def depth_ok(self, idx=slice(None)) -> np.ndarray:
        """(k,) bool: False for the occluded-but-reliable rows."""
        return np.arange(len(self.rows))[idx] < self.n_consistent


@dataclass
class DirectFlow:
    flow: np.ndarray                 # (H, W, 2) float32
    mask: np.ndarray                 # (H, W) bool: cycle-consistent (and appearance-checked)
    reliable: np.ndarray | None      # (H, W) bool, disjoint from mask; None beyond its gap


def _unpack(packed: np.ndarray, width: int) -> np.ndarray:
    return np.unpackbits(packed, axis=1, count=width).astype(bool)


def save_consecutive(root: Path, i: int, j: int, d: DirectFlow) -> None:
    flows = root / FLOWS
    save_atomic(pair_file(flows, i, j, ".npy"), quantise_flow(d.flow))
    save_atomic(pair_file(flows, i, j, ".mask.npy"), np.packbits(d.mask, axis=1))
    if d.reliable is not None:
        save_atomic(pair_file(flows, i, j, ".reliable.npy"), np.packbits(d.reliable, axis=1))


def file_damage(p: Path) -> str | None:
    """Why a stage's file ``p`` cannot be used (empty, cut short, a bad header, bad JSON or
    zip), or None when it loads. Cheap: an .npy is mapped, not read."""
    try:
        if p.stat().st_size == 0:
            return "is empty"
        if p.suffix == ".npy":
            np.load(p, mmap_mode="r")   # reads the header, checks the size against it
        elif p.suffix == ".json":
            json.loads(p.read_text())
        elif p.suffix == ".npz":
            with np.load(p) as z:
                for k in z.files:
                    z[k]
    except Exception as e:  # any damage: short files, bad headers, bad zips, bad JSON
        return f"does not load ({type(e).__name__}: {str(e)[:60]})"
    return None


def consecutive_saved(root: Path, i: int, j: int) -> bool:
    """Whether the flows of the consecutive pair (i, j), both directions, are saved whole
    (a run killed while saving, or a damaged file, leaves one to make again)."""
    flows = root / FLOWS
    pairs = ((i, j), (j, i))
    # a missing file is damage too (file_damage cannot stat it)
    return (all(file_damage(pair_file(flows, a, b, s)) is None for a, b in pairs
                for s in (".npy", ".mask.npy"))
            and all(file_damage(p) is None for a, b in pairs
                    if (p := pair_file(flows, a, b, ".reliable.npy")).exists()))


def load_consecutive(root: Path, i: int, j: int, width: int) -> DirectFlow:
    flows = root / FLOWS
    rel = pair_file(flows, i, j, ".reliable.npy")
    return DirectFlow(dequantise_flow(np.load(pair_file(flows, i, j, ".npy"))),
                      _unpack(np.load(pair_file(flows, i, j, ".mask.npy")), width),
                      _unpack(np.load(rel), width) if rel.exists() else None)
