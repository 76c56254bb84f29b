"""Preparing a scene folder (``data_prep.scene`` reads it) in cached stages: frames,
feature maps, flow (consecutive flows, chains and correspondence pools), depth prior, and
long-term matches.

A stage whose key matches is reused. Its key is the hash of its whole config (its part of
``PrepConfig``, ``data_prep/config.py``) and of its inputs' keys, so a new field of a stage's
config is in that stage's key by construction. Within the flow stage, frames already done are
not recomputed, so an interrupted preparation resumes.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
from dataclasses import asdict
from pathlib import Path
from typing import Callable

import numpy as np

from data_prep.config import PrepConfig
from data_prep.correspondences import compute_correspondences
from data_prep.depth import MotionLayers, motion_depth
from data_prep.depth_validity import depth_validity, erode
from data_prep.descriptors import dense_sift
from data_prep.flow import DIS_MIN_SIDE, flow_size, to_gray
from data_prep.match_filters import (FrameMasks, feature_map_matches, filter_stages,
                                     sample_mask)
from data_prep.matches import Matches, long_range_pairs, sift_matches
from data_prep.patch_check import point_patch_ncc
from data_prep.scene import Scene, settings_hash
from data_prep.scene_files import (DEPTH, DEPTH_VALID, FEATURES, FRAMES, MATCHES, file_damage,
                                   META, POOL_INDEX, POOLS, STAGE_FILES, STAGES, frame_file,
                                   save_atomic, save_json_atomic)
from data_prep.video import existing_input, list_frames, read_video, resize_frames, working_size
from ompp.common.errors import OmppInputError
from ompp.common.units import scaled_threshold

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


def _feature_reader(scene: "Scene", frames_in_play: int) -> Callable[[int], np.ndarray]:
    """Frame -> float32 feature map, read once while the frame stays among the last
    ``frames_in_play`` asked for: the flow and chain loops visit a sliding window of frames,
    and would otherwise re-read each map for every pair it is in."""
    return functools.lru_cache(maxsize=max(2, frames_in_play))(
        lambda t: scene.features(t).astype(np.float32))


def check_working_size(width: int, height: int, cfg: PrepConfig, what: str) -> None:
    """OmppInputError when frames of (width, height) input pixels are too small at their
    working size for the flow (checked before any work, not as the estimator's traceback)."""
    w, h = working_size(width, height, cfg.video.max_side)
    if cfg.flow.method == "dis":
        fw, fh = flow_size(w, h, cfg.flow.min_height)
        if min(fw, fh) < DIS_MIN_SIDE:
            raise OmppInputError(
                f"{what}: frames of {width}x{height} are {w}x{h} at the working size "
                f"(prep.video.max_side={cfg.video.max_side}); DIS flow needs at least "
                f"{DIS_MIN_SIDE} px on each side: give larger frames, a larger "
                "prep.video.max_side or prep.flow.min_height")


def prepare_scene(source: str | Path | np.ndarray, root: str | Path, cfg: PrepConfig,
                  log: Log = print, device="cpu", fov_deg: float | None = None) -> Scene:
    """Build (or reuse) the scene folder for ``source``: a video path, a frame folder, or a
    (T, H, W, 3) uint8 RGB array. Learned models (RAFT, depth, DINOv2) run on ``device``;
    ``fov_deg`` is the camera's horizontal field of view (``CameraConfig.fov_deg``), which
    only a learned depth prior needs: its validity test back-projects the depth."""
    learned = cfg.depth.learned()
    if learned and fov_deg is None:
        raise OmppInputError(f"depth prior {cfg.depth.method!r}: expected the camera's fov_deg "
                             "for its validity test, found none")
    root = Path(root)
    # every later key holds frames_key, so new frames invalidate every stage
    src_fp = source_fingerprint(source)
    frames_key = {"stage": asdict(cfg.video), "inputs": [src_fp]}
    _swap_scene(root, settings_hash(frames_key), log)
    root.mkdir(parents=True, exist_ok=True)
    stages_path = root / STAGES
    stages = {}
    if stages_path.exists():
        try:
            stages = json.loads(stages_path.read_text())
            if not isinstance(stages, dict):
                raise ValueError(f"a {type(stages).__name__}, not an object")
        except (ValueError, UnicodeDecodeError) as e:
            log(f"[prep] warning: {stages_path} is damaged ({str(e)[:60]}): every stage is "
                "made again")
            stages = {}

    def run(name: str, key, fn) -> None:
        fp = settings_hash(key)
        if stages.get(name) == fp:
            problem = stage_damage(root, name)
            if problem is None:
                log(f"[prep] {name}: cached")
                return
            log(f"[prep] warning: the {name} stage's {problem}: making it again")
            if name == "frames":
                stages.clear()   # meta.json, which the flow stage completes, is remade too
        fn(fp)
        stages[name] = fp
        save_json_atomic(stages_path, stages)

    def key(settings, *upstream) -> dict:
        return {"stage": asdict(settings), "inputs": list(upstream)}

    def do_frames():
        video = source if isinstance(source, np.ndarray) else read_video(source)
        if video.ndim != 4 or video.shape[-1] != 3 or video.dtype != np.uint8:
            raise ValueError(f"expected (T, H, W, 3) uint8 frames, got {video.shape} {video.dtype}")
        hi, wi = video.shape[1:3]
        check_working_size(wi, hi, cfg, "video" if isinstance(source, np.ndarray)
                           else repr(str(source)))
        w, h = working_size(wi, hi, cfg.video.max_side)
        save_atomic(root / FRAMES, resize_frames(video, (w, h)))
        save_json_atomic(root / META, dict(
            n_frames=int(video.shape[0]), width=w, height=h, input_width=int(wi),
            input_height=int(hi), source=str(source) if not isinstance(source, np.ndarray)
            else "array"))
        log(f"[prep] frames: {video.shape[0]} frames, input {wi}x{hi}, working {w}x{h}")

    run("frames", frames_key, lambda fp: do_frames())
    feat_key = None
    if cfg.uses_features():
        # which descriptor the maps hold is the matcher's choice
        feat_key = key(cfg.features, frames_key, cfg.matches.method)
        run("features", feat_key, lambda fp: _compute_features(root, cfg, log, device))
    else:
        shutil.rmtree(root / FEATURES, ignore_errors=True)
    flow_key = {**key(cfg.flow, frames_key, feat_key), "chain": asdict(cfg.chain)}

    def do_flow(fp):
        scene = Scene(root)
        feature = _feature_reader(scene, 2 * max(cfg.flow.max_gap, cfg.chain.max_gap) + 2) \
            if cfg.uses_features() else None
        compute_correspondences(root, cfg, fp, log, device, feature)
        meta = json.loads((root / META).read_text())
        index = json.loads((root / POOL_INDEX).read_text())
        meta["flow_pairs"] = sorted([int(k[:5]), int(k[6:])] for k in index)
        meta["max_gap"] = max([abs(a - b) for a, b in meta["flow_pairs"]], default=0)
        save_json_atomic(root / META, meta)

    run("flow", flow_key, do_flow)
    run("depth", key(cfg.depth, flow_key if cfg.depth.method == "motion" else frames_key,
                     fov_deg if learned else None),
        lambda fp: _compute_depth(root, cfg, log, device, fov_deg))
    match_key = key(cfg.matches, feat_key or frames_key, stages.get("depth"))
    run("matches", match_key, lambda fp: _compute_matches(root, cfg, log))
    return Scene(root)


KEPT_SCENES = "scenes-kept"
"""Folder beside a scene folder where scenes of other videos (or other frame settings) are
kept, one per frames-stage key."""
KEEP_SCENES = 2
"""Scenes kept besides the current one; the oldest beyond this are deleted."""


def _frames_key_of(root: Path) -> str | None:
    try:
        return json.loads((root / STAGES).read_text()).get("frames")
    except (OSError, ValueError, AttributeError):
        return None


def _swap_scene(root: Path, frames_fp: str, log: Log) -> None:
    """Before ``root`` is prepared for frames keyed ``frames_fp``: a scene there made from
    other frames (another video given the same work folder) is moved to ``KEPT_SCENES``
    rather than overwritten, and a scene kept there for these frames is brought back."""
    kept = root.parent / KEPT_SCENES
    theirs = _frames_key_of(root) if root.exists() else None
    if theirs is not None and theirs != frames_fp:
        meta = root / META
        try:
            source = json.loads(meta.read_text()).get("source", "?")
        except (OSError, ValueError, AttributeError):
            source = "?"
        kept.mkdir(exist_ok=True)
        shutil.rmtree(kept / theirs, ignore_errors=True)
        os.replace(root, kept / theirs)
        log(f"[prep] {root} holds the scene of other frames ({source}; another video, or "
            f"other prep.video settings): kept in {KEPT_SCENES}/{theirs}, and made anew")
        old = sorted((d for d in kept.iterdir() if d.is_dir() and d.name != frames_fp),
                     key=lambda d: d.stat().st_mtime)
        for d in old[:-KEEP_SCENES]:
            shutil.rmtree(d, ignore_errors=True)
            log(f"[prep] deleted the oldest kept scene {KEPT_SCENES}/{d.name} (at most "
                f"{KEEP_SCENES} kept)")
    if (kept / frames_fp).is_dir() and (not root.exists() or _frames_key_of(root) is None):
        shutil.rmtree(root, ignore_errors=True)   # at most a run's unfinished first stage
        os.replace(kept / frames_fp, root)
        log(f"[prep] the scene of these frames was kept in {KEPT_SCENES}/{frames_fp}: "
            "using it")


def stage_damage(root: Path, name: str) -> str | None:
    """Why the files of the finished stage ``name`` in ``root`` cannot be used (a file
    missing, empty, cut short or not what it claims to be), or None when they are whole.
    Cheap: arrays are checked by their headers and sizes, not read."""
    for pattern in STAGE_FILES[name]:
        optional = pattern.endswith("?")
        pattern = pattern.rstrip("?")
        files = sorted(root.glob(pattern)) if "*" in pattern else [root / pattern]
        for f in files:
            if not f.exists():
                if optional:
                    continue
                return f"file {f.name} is missing"
            why = file_damage(f)
            if why:
                return f"file {f.relative_to(root)} {why}"
    if name == "flow":
        index = json.loads((root / POOL_INDEX).read_text())
        missing = [k for k in index if not (root / POOLS / f"{k}.npy").exists()]
        if missing:
            return f"pool {missing[0]}.npy is missing ({len(missing)} in all)"
    return None


def _compute_features(root: Path, cfg: PrepConfig, log: Log, device) -> None:
    frames = np.load(root / FRAMES, mmap_mode="r")
    out = root / FEATURES
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir()
    if cfg.matches.method == "dinov2":
        from data_prep.dino import DinoFeatures
        net = DinoFeatures(cfg.features.dino_weights, cfg.features.dino_max_side, device)
        extract = net
    else:
        extract = lambda f: dense_sift(to_gray(np.asarray(f)), cfg.features.stride)  # noqa: E731
    for t, f in enumerate(frames):
        feat = extract(np.asarray(f))
        save_atomic(frame_file(out, t, ".npy"), feat.astype(np.float16))
    log(f"[prep] features: {cfg.matches.method} maps "
        f"{feat.shape[1]}x{feat.shape[0]}x{feat.shape[2]} for {len(frames)} frames")


def _compute_depth(root: Path, cfg: PrepConfig, log: Log, device, fov_deg: float | None
                   ) -> None:
    frames = np.load(root / FRAMES, mmap_mode="r")
    dp, ref = cfg.depth, cfg.video.reference_height
    (root / DEPTH_VALID).unlink(missing_ok=True)
    if dp.method == "constant":
        depth = np.full(frames.shape[:3], dp.constant_depth, np.float32)
    elif dp.method == "motion":
        h = frames.shape[1]
        scene = Scene(root)
        layers = MotionLayers(dp.constant_depth, dp.motion_near_depth,
                              scaled_threshold(dp.motion_residual_px, ref, h),
                              scaled_threshold(dp.motion_blur_px, ref, h),
                              epipolar_px=scaled_threshold(dp.motion_epipolar_px, ref, h),
                              independent=dp.motion_independent_depth)
        depth = motion_depth(frames.shape[0], scene.flow, layers, mask=scene.mask)
    elif dp.learned():
        from data_prep.learned_depth import DepthModel
        net = DepthModel(dp.method, dp.weights, device)
        depth = np.stack([net(np.asarray(f)) for f in frames])
        valid = np.stack([depth_validity(z, fov_deg, dp.valid_neighbours,
                                         dp.valid_std, dp.valid_stride)
                          for z in depth])
        save_atomic(root / DEPTH_VALID, valid)
        log(f"[prep] depth: {dp.method}, median {np.median(depth):.3g}, "
            f"{100 * (1 - valid.mean()):.1f}% of pixels outliers")
    else:
        raise ValueError(f"unknown depth prior {dp.method!r}")
    save_atomic(root / DEPTH, depth.astype(np.float16))
    if dp.method in ("constant", "motion"):
        near = float((depth < dp.constant_depth - 1e-3).mean())
        log(f"[prep] depth: {dp.method} prior ({100 * near:.0f}% of pixels nearer)")


def match_masks(scene: Scene, cfg: PrepConfig, frames_used) -> dict[int, np.ndarray] | None:
    """Per frame, the (H, W) mask long-term matches must lie in: the depth validity eroded
    by ``depth_valid_erode_px`` (at 480 rows); None without a validity mask."""
    valid = scene.depth_valid()
    if valid is None:
        return None
    erode_px = scaled_threshold(cfg.matches.depth_valid_erode_px, cfg.video.reference_height,
                                scene.size[1])
    return {f: erode(np.asarray(valid[f]), erode_px) for f in frames_used}


def feature_filters(cfg: PrepConfig, height: int):
    """The filter settings of a feature-map matcher and their density radius in pixels."""
    m = cfg.matches
    filters = m.dino_filters if m.method == "dinov2" else m.dense_filters
    return filters, scaled_threshold(filters.density_radius_px, cfg.video.reference_height, height)


def match_stages(scene: Scene, cfg: PrepConfig, i: int, j: int
                 ) -> list[tuple[str, np.ndarray, np.ndarray]] | None:
    """``filter_stages`` of frames i and j from the scene's feature maps, with the settings
    and masks the matches stage used (``cfg`` is the scene's PrepConfig); None when the
    scene has no feature maps (keypoint matchers)."""
    if not cfg.uses_features():
        return None
    fa, fb = scene.features(i), scene.features(j)
    if fa is None or fb is None:
        return None
    masks = match_masks(scene, cfg, (i, j))
    filters, density = feature_filters(cfg, scene.size[1])
    return filter_stages(fa.astype(np.float32), fb.astype(np.float32), scene.size, filters,
                         density, tuple(FrameMasks(None if masks is None else masks[f])
                                        for f in (i, j)))


def _compute_matches(root: Path, cfg: PrepConfig, log: Log) -> None:
    frames = np.load(root / FRAMES, mmap_mode="r")
    scene = Scene(root)
    h, w = frames.shape[1:3]
    m_cfg = cfg.matches
    if m_cfg.method == "none":
        m = Matches.empty()
    elif m_cfg.method in ("sift", "orb", "dense-sift", "dinov2"):
        pairs = long_range_pairs(frames.shape[0], m_cfg.min_gap,
                                 cfg.match_pairs(frames.shape[0]))
        used = sorted({f for p in pairs for f in p})
        masks = match_masks(scene, cfg, used)
        if m_cfg.method in ("sift", "orb"):
            gray = np.stack([to_gray(np.asarray(f)) for f in frames])
            spacing = scaled_threshold(m_cfg.min_spacing_px, cfg.video.reference_height, h)
            m = sift_matches(gray, pairs, m_cfg.sift_features, m_cfg.ratio, spacing,
                             m_cfg.method)
            if masks is not None:
                m = m.filtered(lambda k, xy: sample_mask(masks[m.pairs[k][0]], xy[:, :2])
                               & sample_mask(masks[m.pairs[k][1]], xy[:, 2:]))
        else:
            filters, density = feature_filters(cfg, h)
            feats = {f: scene.features(f).astype(np.float32) for f in used}
            m = feature_map_matches(feats, pairs, (w, h), filters, density, valid=masks)
    else:
        raise ValueError(f"unknown matcher {m_cfg.method!r}")
    if m_cfg.min_patch_ncc > -1 and len(m):
        r = max(1, round(scaled_threshold(m_cfg.patch_radius_px, cfg.video.reference_height, h)))
        m = m.filtered(lambda k, xy: point_patch_ncc(
            np.asarray(frames[m.pairs[k][0]]), np.asarray(frames[m.pairs[k][1]]), xy[:, :2],
            xy[:, 2:], r) >= m_cfg.min_patch_ncc)
    m.save(root / MATCHES)
    log(f"[prep] matches: {len(m)} over {len(m.pairs)} frame pairs ({m_cfg.method})")
