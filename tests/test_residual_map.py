"""Draws that follow the fit's running error (``train.residual_sampling``,
``ompp.fit.residual_map``): hand-computed updates, the draw moving to where the error is,
and a fit that is the same with and without the draw ahead and after a resume."""

import dataclasses

import numpy as np
import pytest
import torch

from ompp.common.options import RunOptions
from ompp.config import TrainConfig
from ompp.fit.residual_map import (ResidualMap, cell_index, cell_shape, draw_factor,
                                   running_update)
from ompp.fit.sampler import CorrespondenceSampler
from ompp.fit.training import fit


def test_cells_cover_the_frame_and_clip_outside_pixels():
    assert cell_shape(100, 50, 32) == (2, 4)
    xy = np.array([[0, 0], [99, 49], [33, 40], [-5, 500]], np.float32)
    assert cell_index(xy, 32, (2, 4)).tolist() == [0, 7, 5, 4]


def test_running_update_moves_only_the_cells_reached_by_their_mean_error():
    r = np.ones((2, 3))
    out = running_update(r, np.array([1, 1, 0]), np.array([2, 2, 0]),
                         np.array([3.0, 5.0, 11.0]), keep=0.75)
    # frame 1 cell 2: 0.75 * 1 + 0.25 * mean(3, 5) = 1.75; frame 0 cell 0: 0.75 + 2.75
    assert out.tolist() == [[3.5, 1, 1], [1, 1, 1.75]]
    assert r.tolist() == [[1, 1, 1], [1, 1, 1]]   # a new array


def test_draw_factor_is_one_at_share_zero_and_the_error_ratio_at_share_one():
    row = np.array([1.0, 3.0])
    assert draw_factor(row, np.array([0, 1]), 0.0).tolist() == [1, 1]
    assert draw_factor(row, np.array([0, 1]), 1.0).tolist() == [0.5, 1.5]
    assert draw_factor(row, np.array([0, 1]), 0.5).tolist() == [0.75, 1.25]
    assert draw_factor(np.zeros(2), np.array([1]), 1.0).tolist() == [1]


def test_observations_are_folded_in_two_steps_late_and_in_step_order():
    m = ResidualMap(1, (64, 32), 32, keep=0.5)
    xy = np.array([[1.0, 1.0]])
    m.observe(3, np.array([0]), xy, np.array([9.0]))
    m.observe(2, np.array([0]), xy, np.array([5.0]))
    m.settle(4)                       # step 2 only
    assert m.residual[0].tolist() == [3.0, 1.0]
    m.settle(5)                       # then step 3
    assert m.residual[0].tolist() == [6.0, 1.0]


CFG = TrainConfig(pairs_per_batch=6, points_per_pair=64, pair_max_gap=3, curriculum_start=6,
                  curriculum_grow=2, curriculum_every=5, sample_replace=True)


@pytest.mark.parametrize("replace", [True, False])
def test_a_cell_that_misses_is_drawn_more_often(small_scene, replace):
    """The first cell of every frame with ten times the others' error: with residual
    sampling its share of the drawn points grows; without, it is its share of the pools."""
    cell_px = 160.0 * small_scene.size[1] / 480     # the sampler's cells of 160 px at 480 rows
    shape = cell_shape(*small_scene.size, cell_px)

    def hot_share(share):
        cfg = dataclasses.replace(CFG, residual_sampling=share, residual_cell_px=160.0,
                                  sample_replace=replace)
        s = CorrespondenceSampler(small_scene, cfg, seed=1)
        if s.residual is not None:
            assert s.residual.shape == shape
            s.residual.residual[:, 0] = 10.0
        counts = []
        for step in range(20):
            b = s.sample(step)
            counts.append((cell_index(b.xy_src[b.flow].numpy(), cell_px, shape) == 0).mean())
        return float(np.mean(counts))

    base, more = hot_share(0.0), hot_share(1.0)
    assert 0.02 < base < 0.5, base
    assert more > 2 * base, (base, more)


def _cfg(small_cfg, share, prefetch=True, iterations=30):
    return dataclasses.replace(small_cfg, train=dataclasses.replace(
        small_cfg.train, iterations=iterations, pairs_per_batch=8, points_per_pair=64,
        curriculum_every=5, prefetch=prefetch, residual_sampling=share, checkpoint_every=10))


def _same_params(a, b):
    for (n, p), (_, q) in zip(a.named_parameters(), b.named_parameters()):
        assert torch.equal(p, q), n


def test_residual_sampling_fit_is_the_same_with_and_without_the_draw_ahead(
        small_scene, small_cfg, tmp_path):
    runs = [fit(small_scene, _cfg(small_cfg, 1.0, prefetch), tmp_path / str(prefetch),
                RunOptions(log=lambda m: None)) for prefetch in (False, True)]
    _same_params(runs[0].model, runs[1].model)
    plain = fit(small_scene, _cfg(small_cfg, 0.0), tmp_path / "plain",
                RunOptions(log=lambda m: None))
    differs = any(not torch.equal(p, q) for p, q in zip(plain.model.parameters(),
                                                        runs[1].model.parameters()))
    assert differs, "residual sampling drew the same batches as the plain draw"


def test_an_interrupted_residual_sampling_fit_continues_identically(small_scene, small_cfg,
                                                                    tmp_path):
    cfg = _cfg(small_cfg, 1.0)
    ref = fit(small_scene, cfg, tmp_path / "ref", RunOptions(log=lambda m: None))

    class Crash(Exception):
        pass

    def crash(step, row, model):
        if step == 24:
            raise Crash

    with pytest.raises(Crash):
        fit(small_scene, cfg, tmp_path / "run", RunOptions(log=lambda m: None, on_step=crash))
    res = fit(small_scene, cfg, tmp_path / "run", RunOptions(log=lambda m: None))
    assert res.resumed_from == 20
    _same_params(ref.model, res.model)
