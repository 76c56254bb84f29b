import dataclasses

import numpy as np
import pytest

from ompp.config import TrainConfig, with_fields
from ompp.fit.sampler import (CorrespondenceSampler, curriculum_window, gap_probabilities,
                              pair_weight)


def test_curriculum_window_grows_from_the_centre():
    cfg = TrainConfig(curriculum_start=4, curriculum_grow=2, curriculum_every=10)
    assert curriculum_window(0, 12, cfg) == (4, 8)
    assert curriculum_window(10, 12, cfg) == (3, 9)
    assert curriculum_window(1000, 12, cfg) == (0, 12)
    assert curriculum_window(0, 3, cfg) == (0, 3)


def test_gap_distribution_and_pair_weights():
    cfg = TrainConfig()
    p = gap_probabilities(12, cfg)
    assert p.sum() == pytest.approx(1.0)
    assert np.allclose(p[:4], p[0]) and (np.diff(p[3:]) < 0).all()
    assert pair_weight(1, cfg) == pytest.approx(1.0)
    assert pair_weight(13, cfg) == pytest.approx(0.5)


def test_batches_follow_the_flow(small_scene):
    cfg = TrainConfig(pairs_per_batch=12, points_per_pair=32, pair_max_gap=3,
                      curriculum_start=6, curriculum_grow=2, curriculum_every=5)
    s = CorrespondenceSampler(small_scene, cfg, seed=0)
    b = s.sample(0)
    lo, hi = curriculum_window(0, small_scene.n_frames, cfg)
    for t in (b.t_src, b.t_dst):
        assert ((t >= lo) & (t < hi)).all()
    flow = ~b.longterm
    gaps = (b.t_dst[flow] - b.t_src[flow]).abs()
    assert ((gaps >= 1) & (gaps <= 3)).all()
    # flow targets are source + stored flow, and only pixels of the pair's pool are drawn
    for k in np.flatnonzero(flow.numpy())[:50]:
        i, j = int(b.t_src[k]), int(b.t_dst[k])
        pool = small_scene.pool(i, j)
        row = np.flatnonzero((pool.xy() == b.xy_src[k].numpy()).all(1))
        assert len(row) == 1
        assert np.allclose(b.xy_dst[k].numpy(), pool.xy(row)[0] + pool.flow(row)[0], atol=1e-4)
        if abs(j - i) == 1:
            x, y = (int(v) for v in b.xy_src[k])
            assert small_scene.mask(i, j)[y, x]
    assert np.allclose(b.weight[flow].numpy(), pair_weight(gaps.numpy(), cfg))


def test_longterm_half_of_the_pairs(small_scene):
    cfg = TrainConfig(pairs_per_batch=10, points_per_pair=16, curriculum_start=100,
                      batch_layout="split")
    b = CorrespondenceSampler(small_scene, cfg, seed=1).sample(0)
    assert b.longterm.any() and (~b.longterm).any()
    lt = b.longterm
    assert ((b.t_dst[lt] - b.t_src[lt]).abs() >= 5).all()


def test_occluded_but_reliable_flow_supervises_position_only(small_video, small_cfg, tmp_path):
    """With ``reliable_max_gap`` the crossing objects of the synthetic video give occluded-
    but-reliable pixels; the sampler draws them with depth_ok False and the depth term
    of the loss ignores them."""
    import dataclasses

    import torch

    from data_prep.prepare import prepare_scene
    from ompp.model.tracker import TrackerModel
    from ompp.fit.objective import loss_terms
    prep = with_fields(small_cfg.prep, {"flow.reliable_max_gap": 2,
                                        "matches.method": "dense-sift"})
    scene = prepare_scene(small_video.frames, tmp_path, prep, log=lambda m: None)
    n_reliable = {(i, j): len(scene.pool(i, j)) - scene.pool(i, j).n_consistent
                  for i, j in scene.flow_pairs()}
    assert sum(v for (i, j), v in n_reliable.items() if abs(j - i) <= 2) > 0
    assert all(v == 0 for (i, j), v in n_reliable.items() if abs(j - i) > 2)
    assert scene.features(0) is not None
    for i in range(scene.n_frames - 1):  # disjoint from the direct flow's consistent pixels
        assert not (scene.reliable(i, i + 1) & scene.mask(i, i + 1)).any()
    cfg = TrainConfig(pairs_per_batch=64, points_per_pair=64, pair_max_gap=2,
                      curriculum_start=12, longterm_fraction=0.0)
    b = CorrespondenceSampler(scene, cfg, seed=0).sample(0)
    assert b.depth_ok.dtype == torch.bool and len(b.depth_ok) == len(b)
    hidden = ~b.depth_ok
    assert hidden.any() and b.depth_ok.any()
    for k in np.flatnonzero(hidden.numpy())[:20]:
        i, j = int(b.t_src[k]), int(b.t_dst[k])
        pool = scene.pool(i, j)
        row = np.flatnonzero((pool.xy() == b.xy_src[k].numpy()).all(1))
        assert len(row) == 1 and not pool.depth_ok(row)[0]
        if abs(j - i) == 1:
            x, y = (int(v) for v in b.xy_src[k])
            assert scene.reliable(i, j)[y, x] and not scene.mask(i, j)[y, x]
    model = TrackerModel(torch.from_numpy(scene.depth()), small_cfg, seed=small_cfg.train.seed)
    only_hidden = dataclasses.replace(b, depth_ok=torch.zeros_like(b.depth_ok))
    assert loss_terms(model, only_hidden, small_cfg.loss, 0).depth.item() == 0.0
    assert loss_terms(model, b, small_cfg.loss, 0).depth.item() > 0.0


def test_weighted_sample_without_replacement_follows_the_weights():
    from ompp.fit.sampler import weighted_sample
    rng = np.random.default_rng(0)
    prob = np.array([1.0, 2.0, 4.0, 1.0])
    picks = [weighted_sample(prob, 2, rng) for _ in range(4000)]
    assert all(len(set(p.tolist())) == 2 for p in picks)
    # P(first draw = k) is prob_k / sum: the single draw is the proportional case
    first = np.bincount([int(weighted_sample(prob, 1, rng)[0]) for _ in range(8000)],
                        minlength=4) / 8000
    assert np.allclose(first, prob / prob.sum(), atol=0.02)
    assert sorted(weighted_sample(prob, 9, rng).tolist()) == [0, 1, 2, 3]


def test_flow_points_of_a_pair_are_distinct(small_scene):
    """Each pair's draw (one pair a batch here: two draws of one pair may share points)."""
    cfg = TrainConfig(pairs_per_batch=1, points_per_pair=256, curriculum_start=100,
                      longterm_pairs=0)

    def keys(b):
        return np.stack([b.t_src.numpy(), b.t_dst.numpy(), b.xy_src[:, 0].numpy(),
                         b.xy_src[:, 1].numpy()], 1)

    plain = CorrespondenceSampler(small_scene, cfg, seed=3)
    dup = CorrespondenceSampler(small_scene, dataclasses.replace(cfg, sample_replace=True),
                                seed=3)
    repeats = 0
    for step in range(16):
        k = keys(plain.sample(step))
        assert len(np.unique(k, axis=0)) == len(k)
        k = keys(dup.sample(step))
        repeats += len(k) - len(np.unique(k, axis=0))
    assert repeats > 0   # with replacement: duplicates


def test_stacked_batch_adds_longterm_pairs_of_b_points(small_scene):
    cfg = TrainConfig(pairs_per_batch=6, points_per_pair=32, curriculum_start=100,
                      longterm_pairs=5)
    s = CorrespondenceSampler(small_scene, cfg, seed=1)
    sizes = np.diff(small_scene.matches().offsets)
    assert s.longterm_points == min(1024, max(4, int(sizes.min())))
    b = s.sample(0)
    pairs = {(int(i), int(j)) for i, j, lt in zip(b.t_src, b.t_dst, b.longterm) if not lt}
    assert int((~b.longterm).sum()) <= 6 * 32 and len(pairs) >= 1
    assert 0 < int(b.longterm.sum()) <= 5 * s.longterm_points
    if sizes.min() >= 4:   # every pair has at least b matches: exactly b from each
        assert int(b.longterm.sum()) == 5 * s.longterm_points
    split = CorrespondenceSampler(small_scene, dataclasses.replace(cfg, batch_layout="split"),
                                  seed=1).sample(0)
    assert int(split.longterm.sum()) > 0 and int((~split.longterm).sum()) <= 3 * 32


def test_pairs_their_checks_left_empty_are_never_drawn(tmp_path):
    """A video of noise: the patch test leaves every pair more than a frame apart without a
    correspondence; the fit still draws its batches, from the consecutive pairs."""
    from data_prep.prepare import prepare_scene
    from ompp.config import tiny
    frames = np.random.default_rng(0).integers(0, 256, (6, 48, 64, 3), dtype=np.uint8)
    cfg = with_fields(tiny(), {"prep.video.max_side": None, "prep.matches.method": "none"})
    assert cfg.prep.flow.patch_min_ncc > -1      # the preset's test is on
    scene = prepare_scene(frames, tmp_path, cfg.prep, log=lambda m: None)
    empty = [p for p in scene.flow_pairs() if scene.pool_size(*p) == 0]
    assert empty and all(abs(i - j) > 1 for i, j in empty)
    s = CorrespondenceSampler(scene, dataclasses.replace(cfg.train, curriculum_start=6), 0)
    assert not s.pairs & set(empty)
    for step in range(10):
        b = s.sample(step)
        assert len(b) > 0 and ((b.t_dst - b.t_src).abs() == 1).all()
