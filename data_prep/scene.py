"""The on-disk scene folder: every input of the optimisation, each stage cached.

Layout (documented in data_prep/README.md)::

    scene/
      stages.json            fingerprint of the settings each finished stage was made with
      meta.json              frame count, working and input size
      frames.npy             (T, H, W, 3) uint8 RGB at the working size
      flows/I_J.npy          (H, W, 2) float16 direct flow from frame I to frame J
      masks/I_J.npy          (H, W) bool, forward-backward consistent
      chained_flows/I_J.npy  chained flow where chaining filled or extended I -> J
      chained_masks/I_J.npy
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
import shutil
from dataclasses import asdict
from pathlib import Path
from typing import Callable

import numpy as np

from data_prep.flow import (chain_step, colour_consistent, cycle_mask, dis_flow, pixel_grid,
                            scaled_threshold, to_gray)
from data_prep.depth import motion_depth
from data_prep.descriptors import dense_sift
from data_prep.match_filters import feature_map_matches
from data_prep.matches import Matches, long_range_pairs, sift_matches
from data_prep.video import existing_input, read_video, resize_frames, working_size
from ompp.config import PrepConfig

Log = Callable[[str], None]


def _fingerprint(obj) -> str:
    return hashlib.sha1(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:12]


def source_fingerprint(source: str | Path | np.ndarray) -> str:
    """Identity of the input: a hash of its content (the array, or the names and bytes of
    the files). Content rather than paths or times, so that a copied or re-mounted video
    keeps its caches and an edited one loses them."""
    h = hashlib.sha1()
    if isinstance(source, np.ndarray):
        h.update(np.ascontiguousarray(source).tobytes())
        return h.hexdigest()[:12]
    p = existing_input(source).resolve()
    files = sorted(f for f in p.iterdir() if f.is_file()) if p.is_dir() else [p]
    for f in files:
        h.update(f.name.encode() + b"\0")
        with open(f, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 22), b""):
                h.update(chunk)
    return h.hexdigest()[:12]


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

    def _pick(self, kind: str, i: int, j: int) -> Path:
        name = f"{i:05d}_{j:05d}.npy"
        chained = self.root / f"chained_{kind}" / name
        return chained if chained.exists() else self.root / kind / name

    def flow(self, i: int, j: int) -> np.ndarray:
        """(H, W, 2) float16 memory map of the flow from frame i to frame j (the chained
        version where chaining filled or extended it)."""
        return np.load(self._pick("flows", i, j), mmap_mode="r")

    def mask(self, i: int, j: int) -> np.ndarray:
        """(H, W) bool memory map: where ``flow(i, j)`` is trusted."""
        return np.load(self._pick("masks", i, j), mmap_mode="r")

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
        fn(fp)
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

    run("frames", frames_key, lambda fp: do_frames())
    flow_key = frames_key + [c[k] for k in ("flow_method", "dis_preset", "flow_max_gap",
                                            "cycle_threshold_px", "reference_height",
                                            "flow_min_height")]
    run("flow", flow_key, lambda fp: _compute_flows(root, cfg, fp, log))
    chain_key = flow_key + [c["chain_max_gap"], c["chain_rgb_threshold"]]
    run("chain", chain_key, lambda fp: _chain_flows(root, cfg, log))
    depth_key = [c[k] for k in ("depth_prior", "constant_depth", "motion_near_depth",
                                "motion_residual_px", "motion_blur_px", "motion_epipolar_px",
                                "motion_independent_depth")]
    run("depth", (chain_key if cfg.depth_prior == "motion" else frames_key) + depth_key,
        lambda fp: _compute_depth(root, cfg, log))
    match_key = frames_key + [c[k] for k in ("matches", "match_min_gap", "match_max_pairs",
                                             "sift_features", "match_ratio",
                                             "match_min_spacing_px", "reference_height",
                                             "dense_filters", "dense_stride")]
    run("matches", match_key, lambda fp: _compute_matches(root, cfg, log))
    return Scene(root)


def _compute_flows(root: Path, cfg: PrepConfig, fingerprint: str, log: Log) -> None:
    frames = np.load(root / "frames.npy", mmap_mode="r")
    n, h = frames.shape[0], frames.shape[1]
    # pairs already on disk are reused only if they were made with these very settings
    marker = root / "flows" / "settings.txt"
    if not marker.exists() or marker.read_text() != fingerprint:
        for sub in ("flows", "masks"):
            shutil.rmtree(root / sub, ignore_errors=True)
    (root / "flows").mkdir(exist_ok=True)
    (root / "masks").mkdir(exist_ok=True)
    marker.write_text(fingerprint)
    thr = scaled_threshold(cfg.cycle_threshold_px, cfg.reference_height, h)
    gray = [to_gray(np.asarray(f)) for f in frames]
    pairs = [(i, j) for i in range(n) for j in range(i + 1, min(n, i + cfg.flow_max_gap + 1))]
    for k, (i, j) in enumerate(pairs):
        paths = {d: (root / "flows" / f"{a:05d}_{b:05d}.npy", root / "masks" / f"{a:05d}_{b:05d}.npy")
                 for d, (a, b) in (("f", (i, j)), ("b", (j, i)))}
        if not all(p.exists() for ps in paths.values() for p in ps):
            fwd = dis_flow(gray[i], gray[j], cfg.dis_preset, cfg.flow_min_height)
            bwd = dis_flow(gray[j], gray[i], cfg.dis_preset, cfg.flow_min_height)
            mf = cycle_mask(fwd, bwd, thr)
            mb = cycle_mask(bwd, fwd, thr)
            for d, fl, m in (("f", fwd, mf), ("b", bwd, mb)):
                _save_atomic(paths[d][1], m)
                _save_atomic(paths[d][0], fl.astype(np.float16))
        if (k + 1) % max(1, len(pairs) // 5) == 0:
            log(f"[prep] flow: {k + 1}/{len(pairs)} pairs")
    log(f"[prep] flow: {2 * len(pairs)} flows, cycle threshold {thr:.2f} px")


def _chain_flows(root: Path, cfg: PrepConfig, log: Log) -> None:
    """Chained flows (see PrepConfig.chain_max_gap), then the pair list and count maps."""
    frames = np.load(root / "frames.npy", mmap_mode="r")
    meta = json.loads((root / "meta.json").read_text())
    direct = {(int(f.stem[:5]), int(f.stem[6:])) for f in (root / "flows").glob("*_*.npy")
              if not f.name.endswith(".tmp.npy")}
    n, h, w = frames.shape[:3]
    grid = pixel_grid(h, w)
    pairs = set(direct)
    filled = 0
    for sub in ("chained_flows", "chained_masks"):
        shutil.rmtree(root / sub, ignore_errors=True)
        (root / sub).mkdir()
    for i in range(n) if cfg.chain_max_gap > 0 else []:
        src = np.asarray(frames[i])
        for d in (1, -1):
            pos, ok = grid.copy(), np.ones((h, w), bool)
            for k in range(1, cfg.chain_max_gap + 1):
                a, j = i + d * (k - 1), i + d * k
                if not 0 <= j < n:
                    break
                fl = np.asarray(np.load(root / "flows" / f"{a:05d}_{j:05d}.npy"), np.float32)
                pos, ok = chain_step(pos, ok, fl, np.load(root / "masks" / f"{a:05d}_{j:05d}.npy"))
                ok &= colour_consistent(src, np.asarray(frames[j]), pos, cfg.chain_rgb_threshold)
                if k == 1:
                    continue  # the chain of one link is the direct flow
                name = f"{i:05d}_{j:05d}.npy"
                chained = pos - grid
                if (i, j) in direct:
                    dm = np.load(root / "masks" / name)
                    take = ok & ~dm
                    if not take.any():
                        continue
                    df = np.asarray(np.load(root / "flows" / name), np.float32)
                    chained = np.where(take[..., None], chained, df)
                    mask = dm | take
                    filled += int(take.sum())
                else:
                    mask = ok
                _save_atomic(root / "chained_masks" / name, mask)
                _save_atomic(root / "chained_flows" / name, chained.astype(np.float16))
                pairs.add((i, j))
    scene = Scene(root)
    counts = np.zeros((n, h, w), np.uint8)
    for i, j in pairs:
        counts[i] += scene.mask(i, j)
    _save_atomic(root / "counts.npy", counts)
    meta["flow_pairs"] = sorted(pairs)
    (root / "meta.json").write_text(json.dumps(meta))
    log(f"[prep] chain: {len(pairs)} flow pairs in all ({len(pairs) - len(direct)} chained only,"
        f" {filled} direct pixels filled)")


def _compute_depth(root: Path, cfg: PrepConfig, log: Log) -> None:
    frames = np.load(root / "frames.npy", mmap_mode="r")
    if cfg.depth_prior == "constant":
        depth = np.full(frames.shape[:3], cfg.constant_depth, np.float32)
    elif cfg.depth_prior == "motion":
        h = frames.shape[1]
        scene = Scene(root)
        depth = motion_depth(frames.shape[0], scene.flow, cfg.constant_depth, cfg.motion_near_depth,
                             scaled_threshold(cfg.motion_residual_px, cfg.reference_height, h),
                             scaled_threshold(cfg.motion_blur_px, cfg.reference_height, h),
                             epipolar_px=scaled_threshold(cfg.motion_epipolar_px,
                                                          cfg.reference_height, h),
                             independent=cfg.motion_independent_depth, mask=scene.mask)
    else:
        raise ValueError(f"unknown depth prior {cfg.depth_prior!r}")
    _save_atomic(root / "depth.npy", depth)
    near = float((depth < cfg.constant_depth - 1e-3).mean())
    log(f"[prep] depth: {cfg.depth_prior} prior ({100 * near:.0f}% of pixels nearer)")


def _compute_matches(root: Path, cfg: PrepConfig, log: Log) -> None:
    frames = np.load(root / "frames.npy", mmap_mode="r")
    h, w = frames.shape[1:3]
    if cfg.matches == "none":
        m = Matches.empty()
    elif cfg.matches in ("sift", "dense-sift"):
        pairs = long_range_pairs(frames.shape[0], cfg.match_min_gap, cfg.match_max_pairs)
        gray = np.stack([to_gray(np.asarray(f)) for f in frames])
        if cfg.matches == "sift":
            spacing = scaled_threshold(cfg.match_min_spacing_px, cfg.reference_height, h)
            m = sift_matches(gray, pairs, cfg.sift_features, cfg.match_ratio, spacing)
        else:
            spacing = scaled_threshold(cfg.dense_filters.min_spacing_px, cfg.reference_height, h)
            feats = {f: dense_sift(gray[f], cfg.dense_stride)
                     for f in sorted({f for p in pairs for f in p})}
            m = feature_map_matches(feats, pairs, (w, h), cfg.dense_filters, spacing)
    else:
        raise ValueError(f"unknown matcher {cfg.matches!r}")
    m.save(root / "matches.npz")
    log(f"[prep] matches: {len(m)} over {len(m.pairs)} frame pairs ({cfg.matches})")
