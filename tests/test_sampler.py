import numpy as np
import pytest

from ompp.config import TrainConfig
from ompp.sampler import CorrespondenceSampler, curriculum_window, gap_probabilities, pair_weight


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
    # flow targets are source + stored flow, and only cycle-consistent pixels are drawn
    for k in np.flatnonzero(flow.numpy())[:50]:
        i, j = int(b.t_src[k]), int(b.t_dst[k])
        x, y = (int(v) for v in b.xy_src[k])
        assert small_scene.mask(i, j)[y, x]
        assert np.allclose(b.xy_dst[k].numpy(), [x, y] + small_scene.flow(i, j)[y, x], atol=1e-3)
    assert np.allclose(b.weight[flow].numpy(), pair_weight(gaps.numpy(), cfg))


def test_longterm_half_of_the_pairs(small_scene):
    cfg = TrainConfig(pairs_per_batch=10, points_per_pair=16, curriculum_start=100)
    b = CorrespondenceSampler(small_scene, cfg, seed=1).sample(0)
    assert b.longterm.any() and (~b.longterm).any()
    lt = b.longterm
    assert ((b.t_dst[lt] - b.t_src[lt]).abs() >= 5).all()
