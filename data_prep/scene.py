"""Reading a prepared scene folder (``Scene``); ``data_prep.prepare`` makes it.

The folder's layout and file formats are ``data_prep.scene_files``' (and data_prep/README.md).
Pools and flows are memory-mapped and read as needed.
"""

from __future__ import annotations

import functools
import hashlib
import json
from pathlib import Path

import numpy as np

from data_prep.matches import Matches
from data_prep.scene_files import (COUNTS, DEPTH, DEPTH_VALID, FEATURES, FRAMES, MATCHES,
                                   META, POOL_INDEX, POOLS, STAGES, DirectFlow, Pool, frame_file,
                                   load_consecutive, pair_file, pair_name)


def settings_hash(obj) -> str:
    """Short hash of a JSON-able object (settings, stage keys)."""
    return hashlib.sha1(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:12]


class Scene:
    """Read access to a prepared scene folder."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.meta = json.loads((self.root / META).read_text())
        self._frames = None
        # the last consecutive pair read: flow(i, j) and mask(i, j) are read one after the
        # other by every walk through the frames, and one file load serves both
        self._last_pair: tuple[tuple[int, int], DirectFlow] | None = None

    def fingerprint(self) -> str:
        """Identity of the prepared inputs (their stage fingerprints)."""
        return settings_hash(json.loads((self.root / STAGES).read_text()))

    @property
    def n_frames(self) -> int:
        return self.meta["n_frames"]

    @property
    def size(self) -> tuple[int, int]:
        """Working (width, height)."""
        return self.meta["width"], self.meta["height"]

    @property
    def input_size(self) -> tuple[int, int]:
        return self.meta["input_width"], self.meta["input_height"]

    @property
    def to_input_scale(self) -> tuple[float, float]:
        """Multiply working-pixel (x, y) by this to get input pixels (for pixel centres at
        integers the map is x_in = x * (W_in - 1) / (W - 1))."""
        (w, h), (wi, hi) = self.size, self.input_size
        return (wi - 1) / max(w - 1, 1), (hi - 1) / max(h - 1, 1)

    def frames(self) -> np.ndarray:
        if self._frames is None:
            self._frames = np.load(self.root / FRAMES, mmap_mode="r")
        return self._frames

    def flow_pairs(self) -> list[tuple[int, int]]:
        """Every ordered frame pair (i, j) with a correspondence pool."""
        return [tuple(p) for p in self.meta.get("flow_pairs", [])]

    @functools.cached_property
    def _pool_index(self) -> dict[str, list[int]]:
        return json.loads((self.root / POOL_INDEX).read_text())

    def pool(self, i: int, j: int) -> Pool:
        """The trusted correspondences of frames i -> j (a memory map; see
        ``data_prep.correspondences.Pool``)."""
        name = pair_name(i, j)
        if name not in self._pool_index:
            raise KeyError(f"no correspondences for frames {i} -> {j}: the scene has pairs "
                           f"up to {self.meta.get('max_gap')} frames apart")
        return Pool(np.load(pair_file(self.root / POOLS, i, j, ".npy"), mmap_mode="r"),
                    self._pool_index[name][1])

    def pool_size(self, i: int, j: int) -> int:
        """Correspondences in the pool of frames i -> j (0 where its checks left none)."""
        return self._pool_index[pair_name(i, j)][0]

    def valid_fraction(self, i: int, j: int) -> float:
        """Fraction of frame i's pixels with a trusted correspondence in frame j."""
        w, h = self.size
        return self._pool_index[pair_name(i, j)][2] / (w * h)

    def _consecutive(self, i: int, j: int):
        if abs(i - j) != 1:
            raise ValueError(f"dense flow is kept for consecutive frames only, asked for "
                             f"{i} -> {j}: use Scene.pool for other pairs")
        if self._last_pair is None or self._last_pair[0] != (i, j):
            pair = load_consecutive(self.root, i, j, self.size[0])
            for a in (pair.flow, pair.mask, pair.reliable):
                if a is not None:
                    a.setflags(write=False)   # shared by the callers of this pair
            self._last_pair = ((i, j), pair)
        return self._last_pair[1]

    def flow(self, i: int, j: int) -> np.ndarray:
        """(H, W, 2) float32 flow from frame i to frame j = i +- 1."""
        return self._consecutive(i, j).flow

    def mask(self, i: int, j: int) -> np.ndarray:
        """(H, W) bool: where ``flow(i, j)`` is cycle-consistent (j = i +- 1)."""
        return self._consecutive(i, j).mask

    def reliable(self, i: int, j: int) -> np.ndarray | None:
        """(H, W) bool "occluded but reliable" pixels of i -> i +- 1, or None."""
        return self._consecutive(i, j).reliable

    def features(self, t: int) -> np.ndarray | None:
        """(h, w, C) float16 feature map of frame t, or None when the scene has none."""
        p = frame_file(self.root / FEATURES, t, ".npy")
        return np.load(p) if p.exists() else None

    def depth_valid(self) -> np.ndarray | None:
        """(T, H, W) bool validity of a learned depth prior, or None (weight-free priors)."""
        p = self.root / DEPTH_VALID
        return np.load(p, mmap_mode="r") if p.exists() else None

    def counts(self) -> np.ndarray:
        return np.load(self.root / COUNTS, mmap_mode="r")

    def depth(self) -> np.ndarray:
        """(T, H, W) float32 depth prior (stored as float16)."""
        return np.load(self.root / DEPTH).astype(np.float32)

    def matches(self) -> Matches:
        return Matches.load(self.root / MATCHES)
