"""Preparing a scene folder (``data_prep.scene`` reads it) in cached stages: frames,
feature maps, flow (consecutive flows, chains and correspondence pools), depth prior, and
long-term matches.

A stage whose key matches is reused. Its key is the hash of every PrepConfig field it reads
(``STAGE_FIELDS``) and of its inputs' keys. Within the flow stage, frames already done are
not recomputed, so an interrupted preparation resumes.
"""

from __future__ import annotations

import functools
import hashlib
import json
import shutil
from dataclasses import asdict, fields
from pathlib import Path
from typing import Callable

import numpy as np

from data_prep.correspondences import compute_correspondences, frame_file, save_atomic
from data_prep.depth import motion_depth
from data_prep.depth_validity import depth_validity, erode
from data_prep.descriptors import dense_sift
from data_prep.flow import to_gray
from data_prep.match_filters import feature_map_matches, filter_stages, sample_mask
from data_prep.matches import Matches, long_range_pairs, sift_matches
from data_prep.scene import Scene, settings_hash
from data_prep.video import existing_input, list_frames, read_video, resize_frames, working_size
from ompp.config import CameraConfig, PrepConfig
from ompp.units import scaled_threshold

Log = Callable[[str], None]


def source_fingerprint(source: str | Path | np.ndarray) -> str:
    """Identity of the input: a hash of its content (the array, or the names and bytes of
    the files). Content rather than paths or times, so that a copied or re-mounted video
    keeps its caches and an edited one loses them."""
    h = hashlib.sha1()
    if isinstance(source, np.ndarray):
        h.update(np.ascontiguousarray(source).tobytes())
        return h.hexdigest()[:12]
    p = existing_input(source).resolve()
    # the frames only: the project's own outputs written into the folder (``--out``)
    # must not make every rerun prepare again
    files = list_frames(p) if p.is_dir() else [p]
    for f in files:
        h.update(f.name.encode() + b"\0")
        with open(f, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 22), b""):
                h.update(chunk)
    return h.hexdigest()[:12]


def uses_features(cfg: PrepConfig) -> bool:
    """The matcher works on dense feature maps, which then also serve the flow checks."""
    return cfg.matches in ("dinov2", "dense-sift")


def _feature_reader(scene: "Scene", frames_in_play: int) -> Callable[[int], np.ndarray]:
    """Frame -> float32 feature map, read once while the frame stays among the last
    ``frames_in_play`` asked for: the flow and chain loops visit a sliding window of frames,
    and would otherwise re-read each map for every pair it is in."""
    return functools.lru_cache(maxsize=max(2, frames_in_play))(
        lambda t: scene.features(t).astype(np.float32))


STAGE_FIELDS: dict[str, tuple[str, ...]] = {
    "frames": ("max_side",),
    "features": ("matches", "dense_stride", "dino_weights", "dino_max_side"),
    "flow": ("flow_method", "dis_preset", "flow_max_gap", "cycle_threshold_px",
             "reference_height", "flow_min_height", "flow_weights", "raft_variant",
             "raft_iterations", "reliable_max_gap", "reliable_single_px", "reliable_double_px",
             "chain_max_gap", "chain_rgb_threshold", "chain_rgb_metric", "chain_restart",
             "chain_min_cos", "appearance_min_gap", "appearance_min_cos", "pool_points",
             "pool_seed"),
    "depth": ("depth_prior", "constant_depth", "motion_near_depth", "motion_residual_px",
              "motion_blur_px", "motion_epipolar_px", "motion_independent_depth",
              "depth_weights", "depth_valid_neighbours", "depth_valid_std",
              "depth_valid_stride"),
    "matches": ("matches", "match_min_gap", "match_max_pairs", "sift_features", "match_ratio",
                "match_min_spacing_px", "reference_height", "dense_filters", "dense_stride",
                "dino_filters", "depth_valid_erode_px", "appearance_min_gap",
                "appearance_min_cos"),
}
"""The PrepConfig fields each stage reads. A stage's cache key is all of them plus its
inputs' keys; ``stage_settings`` refuses a PrepConfig with a field in no stage, so a new
field can never be left out of every key (which would silently reuse a stale stage)."""


def stage_settings(cfg: PrepConfig, stage: str) -> dict:
    """{field: value} of what ``stage`` reads from ``cfg`` (``STAGE_FIELDS``)."""
    names = {f.name for f in fields(cfg)}
    listed = {n for group in STAGE_FIELDS.values() for n in group}
    if names - listed or listed - names:
        raise RuntimeError(f"STAGE_FIELDS and {type(cfg).__name__} disagree: in no stage "
                           f"{sorted(names - listed)}, no such field {sorted(listed - names)}")
    d = asdict(cfg)
    return {n: d[n] for n in STAGE_FIELDS[stage]}


def prepare_scene(source: str | Path | np.ndarray, root: str | Path, cfg: PrepConfig,
                  log: Log = print, device="cpu", fov_deg: float = CameraConfig.fov_deg) -> Scene:
    """Build (or reuse) the scene folder for ``source``: a video path, a frame folder, or a
    (T, H, W, 3) uint8 RGB array. Learned models (RAFT, depth, DINOv2) run on ``device``;
    ``fov_deg`` is the camera's, for the depth validity test."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    stages_path = root / "stages.json"
    stages = json.loads(stages_path.read_text()) if stages_path.exists() else {}

    def run(name: str, key, fn) -> None:
        fp = settings_hash(key)
        if stages.get(name) == fp:
            log(f"[prep] {name}: cached")
            return
        fn(fp)
        stages[name] = fp
        stages_path.write_text(json.dumps(stages, indent=1))

    def key(stage: str, *upstream) -> dict:
        return {"stage": stage_settings(cfg, stage), "inputs": list(upstream)}

    # every later key holds frames_key, so new frames invalidate every stage
    src_fp = source_fingerprint(source)
    frames_key = key("frames", src_fp)

    def do_frames():
        video = source if isinstance(source, np.ndarray) else read_video(source)
        if video.ndim != 4 or video.shape[-1] != 3 or video.dtype != np.uint8:
            raise ValueError(f"expected (T, H, W, 3) uint8 frames, got {video.shape} {video.dtype}")
        hi, wi = video.shape[1:3]
        w, h = working_size(wi, hi, cfg.max_side)
        save_atomic(root / "frames.npy", resize_frames(video, (w, h)))
        (root / "meta.json").write_text(json.dumps(dict(
            n_frames=int(video.shape[0]), width=w, height=h, input_width=int(wi),
            input_height=int(hi), source=str(source) if not isinstance(source, np.ndarray)
            else "array")))
        log(f"[prep] frames: {video.shape[0]} frames, input {wi}x{hi}, working {w}x{h}")

    run("frames", frames_key, lambda fp: do_frames())
    feat_key = None
    if uses_features(cfg):
        feat_key = key("features", frames_key)
        run("features", feat_key, lambda fp: _compute_features(root, cfg, log, device))
    else:
        shutil.rmtree(root / "features", ignore_errors=True)
    flow_key = key("flow", frames_key, feat_key)

    def do_flow(fp):
        scene = Scene(root)
        feature = _feature_reader(scene, 2 * max(cfg.flow_max_gap, cfg.chain_max_gap) + 2) \
            if uses_features(cfg) else None
        compute_correspondences(root, cfg, fp, log, device, feature)
        meta = json.loads((root / "meta.json").read_text())
        index = json.loads((root / "pools" / "index.json").read_text())
        meta["flow_pairs"] = sorted([int(k[:5]), int(k[6:])] for k in index)
        meta["max_gap"] = max([abs(a - b) for a, b in meta["flow_pairs"]], default=0)
        (root / "meta.json").write_text(json.dumps(meta))

    run("flow", flow_key, do_flow)
    run("depth", key("depth", flow_key if cfg.depth_prior == "motion" else frames_key, fov_deg),
        lambda fp: _compute_depth(root, cfg, log, device, fov_deg))
    match_key = key("matches", feat_key or frames_key, stages.get("depth"))
    run("matches", match_key, lambda fp: _compute_matches(root, cfg, log))
    return Scene(root)


def _compute_features(root: Path, cfg: PrepConfig, log: Log, device) -> None:
    frames = np.load(root / "frames.npy", mmap_mode="r")
    out = root / "features"
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir()
    if cfg.matches == "dinov2":
        from data_prep.dino import DinoFeatures
        net = DinoFeatures(cfg.dino_weights, cfg.dino_max_side, device)
        extract = net
    else:
        extract = lambda f: dense_sift(to_gray(np.asarray(f)), cfg.dense_stride)  # noqa: E731
    for t, f in enumerate(frames):
        feat = extract(np.asarray(f))
        save_atomic(frame_file(out, t, ".npy"), feat.astype(np.float16))
    log(f"[prep] features: {cfg.matches} maps {feat.shape[1]}x{feat.shape[0]}x{feat.shape[2]} "
        f"for {len(frames)} frames")


def _compute_depth(root: Path, cfg: PrepConfig, log: Log, device, fov_deg: float) -> None:
    frames = np.load(root / "frames.npy", mmap_mode="r")
    (root / "depth_valid.npy").unlink(missing_ok=True)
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
    elif cfg.depth_prior in ("zoedepth", "depth-anything"):
        from data_prep.learned_depth import DepthModel
        net = DepthModel(cfg.depth_prior, cfg.depth_weights, device)
        depth = np.stack([net(np.asarray(f)) for f in frames])
        valid = np.stack([depth_validity(d, fov_deg, cfg.depth_valid_neighbours,
                                         cfg.depth_valid_std, cfg.depth_valid_stride)
                          for d in depth])
        save_atomic(root / "depth_valid.npy", valid)
        log(f"[prep] depth: {cfg.depth_prior}, median {np.median(depth):.3g}, "
            f"{100 * (1 - valid.mean()):.1f}% of pixels outliers")
    else:
        raise ValueError(f"unknown depth prior {cfg.depth_prior!r}")
    save_atomic(root / "depth.npy", depth.astype(np.float16))
    if cfg.depth_prior in ("constant", "motion"):
        near = float((depth < cfg.constant_depth - 1e-3).mean())
        log(f"[prep] depth: {cfg.depth_prior} prior ({100 * near:.0f}% of pixels nearer)")


def match_masks(scene: Scene, cfg: PrepConfig, frames_used) -> dict[int, np.ndarray] | None:
    """Per frame, the (H, W) mask long-term matches must lie in: the depth validity eroded
    by ``depth_valid_erode_px`` (at 480 rows); None without a validity mask."""
    valid = scene.depth_valid()
    if valid is None:
        return None
    erode_px = scaled_threshold(cfg.depth_valid_erode_px, cfg.reference_height, scene.size[1])
    return {f: erode(np.asarray(valid[f]), erode_px) for f in frames_used}


def feature_filters(cfg: PrepConfig, height: int):
    """The filter settings of a feature-map matcher and their density radius in pixels."""
    filters = cfg.dino_filters if cfg.matches == "dinov2" else cfg.dense_filters
    return filters, scaled_threshold(filters.density_radius_px, cfg.reference_height, height)


def match_stages(scene: Scene, cfg: PrepConfig, i: int, j: int
                 ) -> list[tuple[str, np.ndarray, np.ndarray]] | None:
    """``filter_stages`` of frames i and j from the scene's feature maps, with the settings
    and masks the matches stage used (``cfg`` is the scene's PrepConfig); None when the
    scene has no feature maps (keypoint matchers)."""
    if not uses_features(cfg):
        return None
    fa, fb = scene.features(i), scene.features(j)
    if fa is None or fb is None:
        return None
    masks = match_masks(scene, cfg, (i, j))
    filters, density = feature_filters(cfg, scene.size[1])
    return filter_stages(fa.astype(np.float32), fb.astype(np.float32), scene.size, filters,
                         density, None if masks is None else masks[i],
                         None if masks is None else masks[j])


def _compute_matches(root: Path, cfg: PrepConfig, log: Log) -> None:
    frames = np.load(root / "frames.npy", mmap_mode="r")
    scene = Scene(root)
    h, w = frames.shape[1:3]
    if cfg.matches == "none":
        m = Matches.empty()
    elif cfg.matches in ("sift", "orb", "dense-sift", "dinov2"):
        pairs = long_range_pairs(frames.shape[0], cfg.match_min_gap, cfg.match_max_pairs)
        used = sorted({f for p in pairs for f in p})
        masks = match_masks(scene, cfg, used)
        if cfg.matches in ("sift", "orb"):
            gray = np.stack([to_gray(np.asarray(f)) for f in frames])
            spacing = scaled_threshold(cfg.match_min_spacing_px, cfg.reference_height, h)
            m = sift_matches(gray, pairs, cfg.sift_features, cfg.match_ratio, spacing,
                             cfg.matches)
            if masks is not None:
                m = m.filtered(lambda k, xy: sample_mask(masks[m.pairs[k][0]], xy[:, :2])
                               & sample_mask(masks[m.pairs[k][1]], xy[:, 2:]))
        else:
            filters, density = feature_filters(cfg, h)
            feats = {f: scene.features(f).astype(np.float32) for f in used}
            m = feature_map_matches(feats, pairs, (w, h), filters, density, valid=masks)
    else:
        raise ValueError(f"unknown matcher {cfg.matches!r}")
    m.save(root / "matches.npz")
    log(f"[prep] matches: {len(m)} over {len(m.pairs)} frame pairs ({cfg.matches})")
