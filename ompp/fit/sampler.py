"""Drawing training correspondences: flow pairs (from the scene's correspondence pools) and
long-term matches, with the release's partner-frame distribution, pair weights and
curriculum."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from data_prep.scene import Scene
from data_prep.scene_files import FLOW_UNITS
from ompp.common.units import REFERENCE_HEIGHT, scaled_threshold
from ompp.config import TrainConfig
from ompp.fit.residual_map import ResidualMap
from ompp.fit.supervision import SupervisionTracks, draw_supervised


STEP_BYTES_PER_CORRESPONDENCE = 8 * 1024
"""Memory a training step takes per correspondence of its batch (activations kept for the
backward pass): the ``cpu`` model's peak resident memory grew by 7.6 KiB per
correspondence from a batch of 16,384 to one of 131,072 (2 steps each, one thread)."""


def max_batch(cfg: TrainConfig) -> int:
    """The most correspondences a step of ``TrainConfig`` ``cfg`` can draw: every flow pair
    full, every long-term pair full, the supervision points."""
    if cfg.batch_layout == "stacked":
        n = cfg.pairs_per_batch * cfg.points_per_pair + cfg.longterm_pairs * max(
            cfg.longterm_max_points, cfg.points_per_pair)
    else:
        n = cfg.pairs_per_batch * cfg.points_per_pair
    return n + cfg.supervise_points


@dataclass(frozen=True)
class Batch:
    """N correspondences: pixel (x, y) of frame t_src should map to (x, y) of frame t_dst."""

    TENSORS = ("t_src", "xy_src", "t_dst", "xy_dst", "weight", "longterm", "depth_ok",
               "supervised")

    t_src: Tensor      # (N,) long
    xy_src: Tensor     # (N, 2) float
    t_dst: Tensor      # (N,) long
    xy_dst: Tensor     # (N, 2) float
    weight: Tensor     # (N,) pair weight
    longterm: Tensor   # (N,) bool, True for long-term matches
    depth_ok: Tensor   # (N,) bool, False for "occluded but reliable" flow: position only
    supervised: Tensor | None = None  # (N,) bool, True for pairs of external tracks
    counts: tuple[int, int, int] | None = None
    """(flow, long-term, supervised) correspondences, counted on the host where the batch
    was drawn, so that the step needs no read of the device for them (None: counted from
    the tensors, ``kind_counts``)."""

    def __len__(self) -> int:
        return len(self.t_src)

    def kind_counts(self) -> tuple[int, int, int]:
        """(flow, long-term, supervised) correspondences: ``counts``, or read from the
        tensors (three host reads) where the batch was made without them."""
        if self.counts is not None:
            return self.counts
        sup = 0 if self.supervised is None else int(self.supervised.sum())
        return int(self.flow.sum()), int(self.longterm.sum()), sup

    def to(self, device) -> "Batch":
        """The batch on ``device``; to a GPU from pinned memory, without waiting for the
        copy (the step's kernels queue behind it on the same stream)."""
        device = torch.device(device)
        pinned = device.type == "cuda"

        def move(t: Tensor) -> Tensor:
            if pinned and t.device.type == "cpu":
                return t.pin_memory().to(device, non_blocking=True)
            return t.to(device)
        return dataclasses.replace(self, **{
            f: move(getattr(self, f)) for f in self.TENSORS if getattr(self, f) is not None})

    @property
    def flow(self) -> Tensor:
        """(N,) bool: the optical-flow correspondences (neither long-term nor supervised)."""
        return ~self.longterm if self.supervised is None else ~(self.longterm | self.supervised)


def curriculum_window(step: int, n_frames: int, cfg: TrainConfig) -> tuple[int, int]:
    """Frames [lo, hi) in play at ``step``: the central ``curriculum_start`` frames, growing
    by ``curriculum_grow`` every ``curriculum_every`` steps, until the whole video."""
    size = cfg.curriculum_start + cfg.curriculum_grow * (step // max(cfg.curriculum_every, 1))
    size = max(2, min(n_frames, size))
    lo = (n_frames - size) // 2
    return lo, lo + size


def gap_probabilities(max_gap: int, cfg: TrainConfig) -> np.ndarray:
    """P(gap) for gap = 1..max_gap: flat up to ``pair_flat_gaps``, then Gaussian in the gap."""
    g = np.arange(1, max_gap + 1, dtype=np.float64)
    w = np.exp(-np.maximum(g, cfg.pair_flat_gaps) ** 2 / (2 * cfg.pair_sigma ** 2))
    return w / w.sum()


def pair_weight(gap: np.ndarray | int, cfg: TrainConfig) -> np.ndarray:
    """cos((gap - 1) / span * pi / 3): long gaps count less."""
    return np.cos((np.abs(gap) - 1) / cfg.pair_weight_span * math.pi / 3)


RESIDUAL_KEY = "ompp_residual_map"
"""Where ``generator_state`` keeps the running error of ``train.residual_sampling``."""

CANDIDATES_PER_POINT = 4
"""Candidates drawn from a pair's pool per wanted point; the weighted draw picks among them."""

POOL_CACHE_BYTES = 1 << 30
"""Pools are read into memory once, up to this many bytes in all; beyond, they are read
from their memory maps at every draw."""


class CorrespondenceSampler:
    """Draws batches from a prepared scene's correspondence pools and long-term matches."""

    def __init__(self, scene: Scene, cfg: TrainConfig, seed: int,
                 supervision: SupervisionTracks | None = None):
        self.scene = scene
        self.supervision = supervision
        self.cfg = cfg
        self.rng = np.random.default_rng(seed)
        self.n = scene.n_frames
        # a pair whose checks left it no correspondence is never drawn (on a video of
        # noise the patch test empties every pair more than a frame apart)
        self.pairs = {p for p in scene.flow_pairs() if scene.pool_size(*p) > 0}
        if not self.pairs:
            raise ValueError("the scene has no flow pairs to fit")
        self.max_gap = min(cfg.pair_max_gap, max(abs(j - i) for i, j in self.pairs))
        self.p_gap = gap_probabilities(self.max_gap, cfg)
        self.counts = scene.counts()
        self.matches = scene.matches()
        sizes = np.diff(self.matches.offsets)
        # the "stacked" layout's b: every long-term pair gives the same number of points
        self.longterm_points = min(cfg.longterm_max_points, max(
            cfg.longterm_min_points, int(sizes.min()) if len(sizes) else 0))
        self._pools: dict[tuple[int, int], object] = {}
        self._cached_bytes = 0
        self.residual = None   # the fit's running error, with train.residual_sampling
        if cfg.residual_sampling > 0:
            w, h = scene.size
            self.residual = ResidualMap(self.n, (w, h), scaled_threshold(
                cfg.residual_cell_px, REFERENCE_HEIGHT, h), cfg.residual_keep)

    def generator_state(self) -> dict:
        """The random generator's state (what a checkpoint keeps), with the running error
        of ``train.residual_sampling`` under ``RESIDUAL_KEY``."""
        state = self.rng.bit_generator.state
        if self.residual is not None:
            state = {**state, RESIDUAL_KEY: self.residual.state()}
        return state

    def set_generator_state(self, state: dict) -> None:
        state = dict(state)
        residual = state.pop(RESIDUAL_KEY, None)
        if residual is not None and self.residual is not None:
            self.residual.load_state(residual)
        self.rng.bit_generator.state = state

    def observe(self, step: int, batch: "Batch", errors: Tensor) -> None:
        """The pixel errors (N,) of the flow correspondences of step ``step``'s batch, for
        the running error that ``train.residual_sampling`` draws by (nothing without it)."""
        if self.residual is None:
            return
        flow = batch.flow.cpu().numpy()
        self.residual.observe(step, batch.t_src.cpu().numpy()[flow],
                              batch.xy_src.cpu().numpy()[flow], errors.cpu().numpy()[flow])

    def _pool(self, i: int, j: int):
        """The pair's pool and its rows' (n,) sampling weights 1 / sqrt(count + 1)."""
        cached = self._pools.get((i, j))
        if cached is not None:
            return cached
        pool = self.scene.pool(i, j)
        rows = np.array(pool.rows)
        prob = 1.0 / np.sqrt(self.counts[i][rows[:, 1], rows[:, 0]].astype(np.float64) + 1.0)
        nbytes = rows.nbytes + prob.nbytes
        if self._cached_bytes + nbytes <= POOL_CACHE_BYTES:
            pool = dataclasses.replace(pool, rows=rows)
            self._pools[(i, j)] = (pool, prob)
            self._cached_bytes += nbytes
        return pool, prob

    def _flow_pair(self, lo: int, hi: int) -> tuple[int, int] | None:
        for _ in range(20):
            i = int(self.rng.integers(lo, hi))
            g = int(self.rng.choice(np.arange(1, self.max_gap + 1), p=self.p_gap))
            j = i + g * (1 if self.rng.random() < 0.5 else -1)
            if lo <= j < hi and (i, j) in self.pairs:
                return i, j
        return None

    def _flow_points(self, i: int, j: int, m: int
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """m pixels of frame i with a trusted flow to j, drawn from the pair's pool with
        weights 1 / sqrt(count + 1) (without replacement unless ``sample_replace``): sources
        (m', 2), targets (m', 2), and (m',) bool, False where only the "occluded but
        reliable" test vouches for it. m' = min(m, pool size) without replacement."""
        pool, prob = self._pool(i, j)
        if len(pool) == 0:
            return None
        share = self.cfg.residual_sampling
        if self.cfg.sample_replace:
            cand = self.rng.integers(0, len(pool), CANDIDATES_PER_POINT * m)
            p = prob[cand]
            if self.residual is not None:
                p = p * self.residual.factors(i, pool.rows[cand, :2].astype(np.float32), share)
            pick = cand[self.rng.choice(len(cand), size=m, p=p / p.sum())]
        else:
            if self.residual is not None:
                prob = prob * self.residual.factors(i, pool.rows[:, :2].astype(np.float32),
                                                    share)
            pick = weighted_sample(prob, m, self.rng)
        rows = np.asarray(pool.rows[pick])
        src = rows[:, :2].astype(np.float32)
        flow = rows[:, 2:].astype(np.float32) / FLOW_UNITS
        return src, src + flow, pick < pool.n_consistent

    def _longterm_pairs(self, lo: int, hi: int) -> np.ndarray:
        p = self.matches.pairs
        if len(p) == 0:
            return np.zeros(0, np.int64)
        return np.flatnonzero((p[:, 0] >= lo) & (p[:, 1] < hi))

    def _longterm_part(self, k: int, m: int):
        xy = self.matches.of_pair(int(k))
        xy = xy[self.rng.choice(len(xy), size=min(len(xy), m), replace=False)]
        i, j = (int(v) for v in self.matches.pairs[k])
        if self.rng.random() < 0.5:
            return (i, xy[:, :2], j, xy[:, 2:], 1.0, True, True)
        return (j, xy[:, 2:], i, xy[:, :2], 1.0, True, True)

    def sample(self, step: int) -> Batch:
        cfg = self.cfg
        if self.residual is not None:
            self.residual.settle(step)
        lo, hi = curriculum_window(step, self.n, cfg)
        long_idx = self._longterm_pairs(lo, hi)
        if cfg.batch_layout == "stacked":
            n_flow, n_long = cfg.pairs_per_batch, cfg.longterm_pairs if len(long_idx) else 0
            long_points = self.longterm_points
        else:
            n_long = int(round(cfg.pairs_per_batch * cfg.longterm_fraction)) if len(long_idx) else 0
            n_flow, long_points = cfg.pairs_per_batch - n_long, cfg.points_per_pair
        parts = []  # (t_src, xy_src, t_dst, xy_dst, weight, longterm, depth_ok)
        for _ in range(n_flow):
            pair = self._flow_pair(lo, hi)
            pts = pair and self._flow_points(*pair, cfg.points_per_pair)
            if pts:
                i, j = pair
                parts.append((i, pts[0], j, pts[1], float(pair_weight(j - i, cfg)), False,
                              pts[2]))
        for k in self.rng.choice(long_idx, size=n_long) if n_long else []:
            parts.append(self._longterm_part(k, long_points))
        if self.supervision is not None:
            for _ in range(cfg.supervise_pairs):
                got = draw_supervised(self.supervision, lo, hi, cfg.supervise_points, self.rng)
                if got:
                    i, a, j, b = got
                    parts.append((i, a, j, b, 1.0, False, True, True))
        if not parts:
            raise RuntimeError(f"no correspondences in frames [{lo}, {hi}) at step {step}")
        return _collate(parts)


def residual_probe(scene: Scene, per_frame: int, seed: int) -> Batch:
    """A fixed set of flow correspondences that tells how well a model fits each frame:
    up to ``per_frame`` pixels of every frame t with a trusted flow to t + 1 (the last frame
    to t - 1), drawn from its pool at random with ``seed``. ``t_src`` is the frame they
    describe."""
    rng = np.random.default_rng(seed)
    pairs = set(scene.flow_pairs())
    parts = []
    for t in range(scene.n_frames):
        j = t + 1 if (t, t + 1) in pairs else t - 1
        if (t, j) not in pairs:
            continue
        pool = scene.pool(t, j)
        if len(pool) == 0:
            continue
        pick = np.sort(rng.choice(len(pool), size=min(per_frame, len(pool)), replace=False))
        rows = np.asarray(pool.rows[pick])
        src = rows[:, :2].astype(np.float32)
        parts.append((t, src, j, src + rows[:, 2:].astype(np.float32) / FLOW_UNITS, 1.0,
                      False, True))
    if not parts:
        raise ValueError("the scene has no flow correspondences to probe")
    return _collate(parts)


def weighted_sample(prob: np.ndarray, m: int, rng: np.random.Generator) -> np.ndarray:
    """min(m, n) distinct indices of (n,) positive weights, each draw in proportion to the
    weights of those not yet drawn (Efraimidis-Spirakis: the m smallest of E / w, E
    standard exponential), in one O(n) pass."""
    n = len(prob)
    if m >= n:
        return rng.permutation(n)
    keys = rng.standard_exponential(n) / prob
    return np.argpartition(keys, m)[:m]


def _collate(parts) -> Batch:
    """Parts (t_src, xy_src, t_dst, xy_dst, weight, longterm, depth_ok[, supervised]) -> one
    Batch (``supervised`` None when no part has the eighth entry)."""
    ts, xs, td, xd, w, lt, dok, sup = [], [], [], [], [], [], [], []
    with_sup = any(len(p) > 7 for p in parts)
    for part in parts:
        i, a, j, b, weight, long, depth_ok = part[:7]
        n = len(a)
        sup.append(np.full(n, len(part) > 7 and bool(part[7])))
        ts.append(np.full(n, i))
        td.append(np.full(n, j))
        xs.append(a)
        xd.append(b)
        w.append(np.full(n, weight, np.float32))
        lt.append(np.full(n, long))
        dok.append(np.broadcast_to(np.asarray(depth_ok, bool), (n,)))
    cat = np.concatenate
    lt, sup = cat(lt), cat(sup)
    n_long, n_sup = int(lt.sum()), int(sup.sum()) if with_sup else 0
    n_flow = int((~lt & ~sup).sum())
    return Batch(torch.from_numpy(cat(ts)).long(), torch.from_numpy(cat(xs)).float(),
                 torch.from_numpy(cat(td)).long(), torch.from_numpy(cat(xd)).float(),
                 torch.from_numpy(cat(w)), torch.from_numpy(lt),
                 torch.from_numpy(cat(dok)), torch.from_numpy(sup) if with_sup else None,
                 counts=(n_flow, n_long, n_sup))
