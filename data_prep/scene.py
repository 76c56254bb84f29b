"""The on-disk scene folder: every input of the optimisation, each stage cached.

Layout (documented in data_prep/README.md)::

    scene/
      stages.json            fingerprint of the settings each finished stage was made with
      meta.json              frame count, working and input size
      frames.npy             (T, H, W, 3) uint8 RGB at the working size
      flows/I_J.npy          (H, W, 2) float16 flow from frame I to frame J
      masks/I_J.npy          (H, W) bool, forward-backward consistent
      counts.npy             (T, H, W) uint8, partners with a consistent flow per pixel
      depth.npy              (T, H, W) float32 depth prior
      matches.npz            long-term matches (data_prep.matches.Matches)

A stage whose fingerprint matches is reused; a flow pair already on disk is not recomputed,
so an interrupted preparation resumes. Flows and masks are memory-mapped and read as needed.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict
from pathlib import Path
from typing import Callable

import numpy as np

from data_prep.flow import cycle_mask, dis_flow, scaled_threshold, to_gray
from data_prep.matches import Matches, long_range_pairs, sift_matches
from data_prep.video import read_video, resize_frames, working_size
from ompp.config import PrepConfig

Log = Callable[[str], None]


def _fingerprint(obj) -> str:
    return hashlib.sha1(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:12]


def source_fingerprint(source: str | Path | np.ndarray) -> str:
    """Identity of the input: content hash for arrays, names/sizes/mtimes for files."""
    if isinstance(source, np.ndarray):
        return hashlib.sha1(np.ascontiguousarray(source).tobytes()).hexdigest()[:12]
    p = Path(source).resolve()
    files = sorted(p.iterdir()) if p.is_dir() else [p]
    return _fingerprint([str(p)] + [(f.name, f.stat().st_size, f.stat().st_mtime_ns)
                                    for f in files if f.is_file()])


def _save_atomic(path: Path, arr: np.ndarray) -> None:
    tmp = path.with_name(path.name + ".tmp.npy")
    np.save(tmp, arr)
    os.replace(tmp, path)


class Scene:
    """Read access to a prepared scene folder."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.meta = json.loads((self.root / "meta.json").read_text())
        self._frames = None

    def fingerprint(self) -> str:
        """Identity of the prepared inputs (their stage fingerprints)."""
        return _fingerprint(json.loads((self.root / "stages.json").read_text()))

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
            self._frames = np.load(self.root / "frames.npy", mmap_mode="r")
        return self._frames

    def flow_pairs(self) -> list[tuple[int, int]]:
        return [tuple(p) for p in self.meta.get("flow_pairs", [])]

    def has_flow(self, i: int, j: int) -> bool:
        return (self.root / "flows" / f"{i:05d}_{j:05d}.npy").exists()

    def flow(self, i: int, j: int) -> np.ndarray:
        """(H, W, 2) float16 memory map of the flow from frame i to frame j."""
        return np.load(self.root / "flows" / f"{i:05d}_{j:05d}.npy", mmap_mode="r")

    def mask(self, i: int, j: int) -> np.ndarray:
        return np.load(self.root / "masks" / f"{i:05d}_{j:05d}.npy", mmap_mode="r")

    def counts(self) -> np.ndarray:
        return np.load(self.root / "counts.npy", mmap_mode="r")

    def depth(self) -> np.ndarray:
        return np.load(self.root / "depth.npy")

    def matches(self) -> Matches:
        return Matches.load(self.root / "matches.npz")


def prepare_scene(source: str | Path | np.ndarray, root: str | Path, cfg: PrepConfig,
                  log: Log = print) -> Scene:
    """Build (or reuse) the scene folder for ``source``: a video path, a frame folder, or a
    (T, H, W, 3) uint8 RGB array."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    stages_path = root / "stages.json"
    stages = json.loads(stages_path.read_text()) if stages_path.exists() else {}
    c = asdict(cfg)

    def run(name: str, key, fn) -> None:
        fp = _fingerprint(key)
        if stages.get(name) == fp:
            log(f"[prep] {name}: cached")
            return
        fn()
        stages[name] = fp
        stages_path.write_text(json.dumps(stages, indent=1))

    # every later key starts with frames_key, so new frames invalidate every stage
    src_fp = source_fingerprint(source)
    frames_key = [src_fp, c["max_side"]]

    def do_frames():
        video = source if isinstance(source, np.ndarray) else read_video(source)
        if video.ndim != 4 or video.shape[-1] != 3 or video.dtype != np.uint8:
            raise ValueError(f"expected (T, H, W, 3) uint8 frames, got {video.shape} {video.dtype}")
        hi, wi = video.shape[1:3]
        w, h = working_size(wi, hi, cfg.max_side)
        _save_atomic(root / "frames.npy", resize_frames(video, (w, h)))
        (root / "meta.json").write_text(json.dumps(dict(
            n_frames=int(video.shape[0]), width=w, height=h, input_width=int(wi),
            input_height=int(hi), source=str(source) if not isinstance(source, np.ndarray)
            else "array")))
        log(f"[prep] frames: {video.shape[0]} frames, input {wi}x{hi}, working {w}x{h}")

    run("frames", frames_key, do_frames)
    flow_key = frames_key + [c[k] for k in ("flow_method", "dis_preset", "flow_max_gap",
                                            "cycle_threshold_px", "cycle_reference_height")]
    run("flow", flow_key, lambda: _compute_flows(root, cfg, log))
    run("depth", frames_key + [c["depth_prior"], c["constant_depth"]],
        lambda: _compute_depth(root, cfg, log))
    match_key = frames_key + [c[k] for k in ("matches", "match_min_gap", "match_max_pairs",
                                             "sift_features", "match_ratio",
                                             "match_min_spacing_px")]
    run("matches", match_key, lambda: _compute_matches(root, cfg, log))
    return Scene(root)


def _compute_flows(root: Path, cfg: PrepConfig, log: Log) -> None:
    frames = np.load(root / "frames.npy", mmap_mode="r")
    meta = json.loads((root / "meta.json").read_text())
    n, h = frames.shape[0], frames.shape[1]
    (root / "flows").mkdir(exist_ok=True)
    (root / "masks").mkdir(exist_ok=True)
    thr = scaled_threshold(cfg.cycle_threshold_px, cfg.cycle_reference_height, h)
    gray = [to_gray(np.asarray(f)) for f in frames]
    pairs = [(i, j) for i in range(n) for j in range(i + 1, min(n, i + cfg.flow_max_gap + 1))]
    counts = np.zeros(frames.shape[:3], np.uint8)
    for k, (i, j) in enumerate(pairs):
        paths = {d: (root / "flows" / f"{a:05d}_{b:05d}.npy", root / "masks" / f"{a:05d}_{b:05d}.npy")
                 for d, (a, b) in (("f", (i, j)), ("b", (j, i)))}
        if all(p.exists() for ps in paths.values() for p in ps):
            mf = np.load(paths["f"][1])
            mb = np.load(paths["b"][1])
        else:
            fwd = dis_flow(gray[i], gray[j], cfg.dis_preset)
            bwd = dis_flow(gray[j], gray[i], cfg.dis_preset)
            mf = cycle_mask(fwd, bwd, thr)
            mb = cycle_mask(bwd, fwd, thr)
            for d, fl, m in (("f", fwd, mf), ("b", bwd, mb)):
                _save_atomic(paths[d][1], m)
                _save_atomic(paths[d][0], fl.astype(np.float16))
        counts[i] += mf
        counts[j] += mb
        if (k + 1) % max(1, len(pairs) // 5) == 0:
            log(f"[prep] flow: {k + 1}/{len(pairs)} pairs")
    _save_atomic(root / "counts.npy", counts)
    meta["flow_pairs"] = [p for i, j in pairs for p in ((i, j), (j, i))]
    (root / "meta.json").write_text(json.dumps(meta))
    log(f"[prep] flow: {2 * len(pairs)} flows, cycle threshold {thr:.2f} px")


def _compute_depth(root: Path, cfg: PrepConfig, log: Log) -> None:
    frames = np.load(root / "frames.npy", mmap_mode="r")
    if cfg.depth_prior != "constant":
        raise ValueError(f"unknown depth prior {cfg.depth_prior!r}")
    _save_atomic(root / "depth.npy", np.full(frames.shape[:3], cfg.constant_depth, np.float32))
    log(f"[prep] depth: constant {cfg.constant_depth}")


def _compute_matches(root: Path, cfg: PrepConfig, log: Log) -> None:
    frames = np.load(root / "frames.npy", mmap_mode="r")
    if cfg.matches == "none":
        m = Matches.empty()
    elif cfg.matches == "sift":
        pairs = long_range_pairs(frames.shape[0], cfg.match_min_gap, cfg.match_max_pairs)
        gray = np.stack([to_gray(np.asarray(f)) for f in frames])
        m = sift_matches(gray, pairs, cfg.sift_features, cfg.match_ratio,
                         cfg.match_min_spacing_px)
    else:
        raise ValueError(f"unknown matcher {cfg.matches!r}")
    m.save(root / "matches.npz")
    log(f"[prep] matches: {len(m)} over {len(m.pairs)} frame pairs ({cfg.matches})")
