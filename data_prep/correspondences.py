"""The flow stage of the scene folder: direct and chained flows, reduced to correspondence
pools.

The optimisation never needs a whole flow field: each step draws a few hundred pixels of a
frame pair. So instead of every dense field (2 GB for 32 frames at 480p, 7 GB for 100),
the stage keeps, per ordered frame pair (i, j), a *pool*: a uniform random sample, without
replacement, of the pixels with a trusted correspondence, with their flow (at most
``PrepConfig.pool_points`` of them, all of them when None). The sampler then draws from the
pools with the same 1 / sqrt(count + 1) weights as from the dense masks; since a fit draws
about as many points per pair as a pool holds, it sees as many distinct correspondences.
Dense fields are kept for consecutive frames only: chaining walks them, and the depth
prior, the recordings and the notebooks show them.

Each source frame is processed in turn: its chains in both directions walk the consecutive
flows (``chain_step``) while the direct flows of its pairs are computed on demand, a pair
(both directions) at a time, the direction not yet needed held in memory until its source
frame comes (at most about ``flow.max_gap``^2 / 2 fields). Where the direct flow is valid
it wins, and the chain goes on from it (``chain.restart``); elsewhere a valid chain fills
in; beyond ``flow.max_gap`` the chain alone gives the pair.

Its files are listed in ``data_prep.scene_files``.
"""

from __future__ import annotations

import functools
import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from data_prep.config import PrepConfig
from data_prep.flow import (appearance_mask, colour_consistent, cycle_mask, feature_cosine,
                            flow_estimator, occluded_reliable_mask, pixel_grid)
from data_prep.flow_walk import chain_step
from data_prep.patch_check import patch_ncc_map
from data_prep.scene_files import (COUNTS, FLOWS, FRAMES, POOL_INDEX, POOL_SETTINGS, POOLS,
                                   DirectFlow, Pool, consecutive_saved, frame_file,
                                   load_consecutive, pair_file,
                                   pair_name, quantise_flow, save_atomic, save_consecutive,
                                   save_json_atomic)
from ompp.common.progress import Progress
from ompp.common.units import REFERENCE_HEIGHT, scaled_threshold

Log = Callable[[str], None]


def draw_pool(consistent: np.ndarray, reliable: np.ndarray | None, flow: np.ndarray,
              size: int | None, rng: np.random.Generator) -> Pool:
    """The pool of (H, W) masks and an (H, W, 2) flow: a uniform sample without replacement
    of ``size`` of the valid pixels (all when None or fewer), consistent ones first.
    ``reliable`` must be disjoint from ``consistent``."""
    w = consistent.shape[1]
    cons = np.flatnonzero(consistent)
    rel = np.flatnonzero(reliable) if reliable is not None else np.zeros(0, np.int64)
    n = len(cons) + len(rel)
    if size is not None and n > size:
        pick = np.sort(rng.choice(n, size, replace=False))
        cut = int(np.searchsorted(pick, len(cons)))
        cons, rel = cons[pick[:cut]], rel[pick[cut:] - len(cons)]
    idx = np.concatenate([cons, rel])
    rows = np.empty((len(idx), 4), np.int16)
    rows[:, 0] = idx % w
    rows[:, 1] = idx // w
    rows[:, 2:] = quantise_flow(flow.reshape(-1, 2)[idx])
    return Pool(rows, len(cons))


class DirectPairs:
    """Direct flows on demand: asking for (a, b) computes the pair in both directions and
    keeps (b, a) until it is asked for."""

    def __init__(self, frames, cfg, feature, device="cpu"):
        h = frames.shape[1]
        self.frames, self.cfg, self.feature = frames, cfg, feature
        self.estimate = flow_estimator(cfg.flow, device)
        self.thr = scaled_threshold(cfg.flow.cycle_threshold_px, cfg.video.reference_height, h)
        self.single = scaled_threshold(cfg.flow.reliable_single_px, cfg.video.reference_height, h)
        self.double = scaled_threshold(cfg.flow.reliable_double_px, cfg.video.reference_height, h)
        self.pending: dict[tuple[int, int], DirectFlow] = {}
        self.computed = 0

    def get(self, a: int, b: int) -> DirectFlow:
        if (a, b) in self.pending:
            return self.pending.pop((a, b))
        fa, fb = np.asarray(self.frames[a]), np.asarray(self.frames[b])
        fwd, bwd = self.estimate(fa, fb), self.estimate(fb, fa)
        self.computed += 1
        self.pending[(b, a)] = self._checked(bwd, fwd, b, a)
        return self._checked(fwd, bwd, a, b)

    def _checked(self, fl, other, a, b) -> DirectFlow:
        cfg = self.cfg
        gap = abs(b - a)
        m = cycle_mask(fl, other, self.thr)
        if self.feature is not None and gap >= cfg.flow.appearance_min_gap:
            m &= appearance_mask(fl, self.feature(a), self.feature(b), cfg.flow.appearance_min_cos)
        rel = None
        if gap <= cfg.flow.reliable_max_gap:
            rel = occluded_reliable_mask(fl, other, self.single, self.double) & ~m
        return DirectFlow(fl.astype(np.float32), m, rel)

    def drop_before(self, t: int) -> None:
        """Forget held flows whose source frame is before t (their frame is done)."""
        for k in [k for k in self.pending if k[0] < t]:
            del self.pending[k]


def compute_correspondences(root: Path, cfg, fingerprint: str, log: Log, device="cpu",
                            feature: Callable[[int], np.ndarray] | None = None) -> None:
    """The flow stage: consecutive dense flows, then per source frame its pools and counts.

    ``cfg`` is the PrepConfig; ``feature(t)`` the frame's float32 feature map when the
    matcher has them (appearance and chain checks). Resumes: a source frame whose pools are
    complete (``pools/IIIII.json``) is not recomputed, nor a consecutive flow on disk, if
    they were made with this ``fingerprint``."""
    frames = np.load(root / FRAMES, mmap_mode="r")
    n, h, w = frames.shape[:3]
    marker = root / POOL_SETTINGS
    if not marker.exists() or marker.read_text() != fingerprint:
        # (the last four are dense fields of an earlier layout: gigabytes)
        for sub in (FLOWS, POOLS, "masks", "reliable", "chained_flows", "chained_masks"):
            shutil.rmtree(root / sub, ignore_errors=True)
    for sub in (FLOWS, POOLS):
        (root / sub).mkdir(exist_ok=True)
    marker.write_text(fingerprint)
    direct = DirectPairs(frames, cfg, feature, device)

    # 1. consecutive flows, kept dense
    with Progress(n - 1, "prep", log, "flow pairs", tenths=False) as bar:
        for i in range(n - 1):
            if not consecutive_saved(root, i, i + 1):
                save_consecutive(root, i, i + 1, direct.get(i, i + 1))
                save_consecutive(root, i + 1, i, direct.get(i + 1, i))
            bar.update(1)
    consecutive = functools.lru_cache(maxsize=4 * (cfg.chain.max_gap + 2))(
        lambda a, b: load_consecutive(root, a, b, w))

    # 2. per source frame: chains in both directions, direct flows, pools
    grid = pixel_grid(h, w)
    sources = _Sources(root, cfg, frames, consecutive, direct, feature, grid)
    filled = 0
    bar = Progress(n, "prep", log, "frames of flow")
    for i in range(n):
        if frame_file(root / POOLS, i, ".json").exists():
            bar.update(1)
            continue
        counts = np.zeros((h, w), np.uint8)
        index = {}
        for d in (-1, 1):   # backward first: it takes the flows held since earlier frames
            filled += _pools_in_direction(sources, i, d, counts, index)
        save_atomic(frame_file(root / POOLS, i, ".counts.npy"), counts)
        save_json_atomic(frame_file(root / POOLS, i, ".json"), index)
        direct.drop_before(i + 1)
        bar.update(1)
    bar.close()

    # 3. assemble the per-frame results
    index, counts = {}, np.zeros((n, h, w), np.uint8)
    for i in range(n):
        index.update(json.loads(frame_file(root / POOLS, i, ".json").read_text()))
        counts[i] = np.load(frame_file(root / POOLS, i, ".counts.npy"))
    save_atomic(root / COUNTS, counts)
    save_json_atomic(root / POOL_INDEX, index)
    for i in range(n):
        frame_file(root / POOLS, i, ".json").unlink()
        frame_file(root / POOLS, i, ".counts.npy").unlink()
    n_direct = sum(1 for k in index if abs(int(k[:5]) - int(k[6:])) <= cfg.flow.max_gap)
    log(f"[prep] flow: {len(index)} frame pairs ({n_direct} direct, {len(index) - n_direct} "
        f"chained only; {2 * direct.computed} {cfg.flow.method} flows computed, {filled} "
        f"direct pixels filled by chains), pools of "
        f"{'all' if cfg.flow.pool_points is None else cfg.flow.pool_points} correspondences")


def settle_disagreements(direct_ok: np.ndarray, direct_flow: np.ndarray,
                         chain_ok: np.ndarray, chain_flow: np.ndarray, threshold_px: float,
                         on_disagree: str) -> tuple[np.ndarray, np.ndarray]:
    """Two answers for the same frame pair: the direct flow (H, W, 2) valid where
    ``direct_ok`` (H, W), and the chain of consecutive flows (H, W, 2) alive where
    ``chain_ok``. Where both speak but land more than ``threshold_px`` apart, the direct
    flow (a consistent but wrong match, common on fast motion) is no longer trusted, and
    with ``on_disagree="drop"`` neither is the chain. ``on_disagree="confirm"`` drops both
    where they disagree and also the direct flow where no living chain can check it: a
    direct flow is kept only where the chain confirms it. Returns the direct flow's
    trusted mask and the chain's (both (H, W) bool)."""
    apart = np.linalg.norm(chain_flow - direct_flow, axis=-1) > threshold_px
    disagree = direct_ok & chain_ok & apart
    if on_disagree not in ("chain", "drop", "confirm"):
        raise ValueError(f"on_disagree: expected 'chain', 'drop' or 'confirm', found "
                         f"{on_disagree!r}")
    if on_disagree == "chain":
        return direct_ok & ~disagree, chain_ok
    direct = direct_ok & ~disagree & (chain_ok if on_disagree == "confirm" else True)
    return direct, chain_ok & ~disagree


@dataclass(frozen=True)
class _Sources:
    """What every frame's pools are drawn from: the scene folder ``root``, the settings,
    the frames (T, H, W, 3), ``consecutive(a, b)`` (the saved flow of neighbours), the
    direct flows of farther pairs, ``feature(i)`` (appearance maps, or None) and the
    (H, W, 2) (x, y) pixel grid."""

    root: Path
    cfg: PrepConfig
    frames: np.ndarray
    consecutive: Callable
    direct: "DirectPairs"
    feature: Callable | None
    grid: np.ndarray


def _pools_in_direction(sources: _Sources, i: int, d: int, counts: np.ndarray,
                        index: dict) -> int:
    """The pools of frame i with the frames after it (d = 1) or before it (d = -1): the
    direct flow up to ``flow.max_gap`` frames away, the chain of consecutive flows (checked
    for colour and, with feature maps, appearance) up to ``chain.max_gap``, and where both
    exist the direct flow with the chain filling its gaps. Each pool is saved, listed in
    ``index`` and added to ``counts`` (partners per pixel). Returns the pixels chains filled."""
    root, cfg, frames, consecutive = sources.root, sources.cfg, sources.frames, sources.consecutive
    direct, feature, grid = sources.direct, sources.feature, sources.grid
    n, h, w = frames.shape[:3]
    src = np.asarray(frames[i])
    feat_i = feature(i) if feature is not None else None
    chain_thr = cfg.chain.rgb_threshold
    reach = max(cfg.flow.max_gap, cfg.chain.max_gap)
    filled = 0
    pos, ok = grid.copy(), np.ones((h, w), bool)
    for k in range(1, reach + 1):
        j = i + d * k
        if not 0 <= j < n:
            break
        walking = k <= cfg.chain.max_gap and cfg.chain.max_gap > 1
        chaining = walking and k > 1   # the chain of one link is the direct flow
        if walking:
            link = consecutive(j - d, j)
            pos, ok = chain_step(pos, ok, link.flow, link.mask)
            ok &= colour_consistent(src, np.asarray(frames[j]), pos, chain_thr,
                                    cfg.chain.rgb_metric)
            if feat_i is not None:
                ok &= feature_cosine(feat_i, feature(j), grid, pos, (w, h)) > \
                    cfg.chain.min_cos
        if k == 1:
            pair = consecutive(i, j)
        elif k <= cfg.flow.max_gap:
            pair = direct.get(i, j)
        else:
            pair = None
        if pair is not None:
            consistent, flow = pair.mask, pair.flow
            if chaining and cfg.chain.agree_px > 0:
                consistent, ok = settle_disagreements(
                    pair.mask, pair.flow, ok, pos - grid,
                    scaled_threshold(cfg.chain.agree_px, REFERENCE_HEIGHT, h),
                    cfg.chain.on_disagree)
            trusted = consistent
            if chaining:   # the direct flow wins where it is trusted
                take = ok & ~consistent
                filled += int(take.sum())
                consistent = consistent | take
                flow = np.where(take[..., None], pos - grid, pair.flow)
            if walking and cfg.chain.restart and k > 1:
                # the chain goes on from the direct flow where that is valid
                pos = np.where(trusted[..., None], grid + pair.flow, pos)
                ok = ok | trusted
            reliable = None if pair.reliable is None else pair.reliable & ~consistent
        elif chaining:
            consistent, flow, reliable = ok, pos - grid, None
        else:
            continue
        if cfg.flow.patch_min_ncc > -1 and k >= cfg.flow.patch_min_gap:
            radius = max(1, round(scaled_threshold(cfg.flow.patch_radius_px, REFERENCE_HEIGHT,
                                                   h)))
            consistent = consistent & (patch_ncc_map(src, np.asarray(frames[j]), flow, radius)
                                       >= cfg.flow.patch_min_ncc)
        rng = np.random.default_rng([cfg.flow.pool_seed, i, j])
        pool = draw_pool(consistent, reliable, flow, cfg.flow.pool_points, rng)
        save_atomic(pair_file(root / POOLS, i, j, ".npy"), pool.rows)
        n_valid = int(consistent.sum() + (0 if reliable is None else reliable.sum()))
        index[pair_name(i, j)] = [len(pool), pool.n_consistent, n_valid]
        counts += consistent
    return filled
