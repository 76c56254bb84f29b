"""The batch drawn ahead (``ompp.fit.prefetch``) changes nothing a fit sees."""

import dataclasses

import torch

from ompp.common.options import RunOptions
from ompp.config import TrainConfig
from ompp.fit.prefetch import PrefetchingSampler
from ompp.fit.sampler import CorrespondenceSampler
from ompp.fit.training import fit

CFG = TrainConfig(pairs_per_batch=6, points_per_pair=32, pair_max_gap=3, curriculum_start=6,
                  curriculum_grow=2, curriculum_every=5)


def same_batch(a, b):
    pairs = [(getattr(a, f), getattr(b, f)) for f in a.TENSORS]
    return a.counts == b.counts and all((x is None and y is None) or torch.equal(x, y)
                                        for x, y in pairs)


def test_batches_and_generator_states_are_the_samplers_own(small_scene):
    plain = CorrespondenceSampler(small_scene, CFG, seed=3)
    with PrefetchingSampler(CorrespondenceSampler(small_scene, CFG, seed=3), 20) as ahead:
        # in order, then a jump (the draw ahead is thrown away and the generator rewound)
        for step in (0, 1, 2, 3, 7, 8, 9, 2):
            assert same_batch(ahead.sample(step), plain.sample(step)), step
            assert ahead.generator_state() == plain.generator_state(), step


def test_a_restored_generator_state_draws_the_same_batches(small_scene):
    plain = CorrespondenceSampler(small_scene, CFG, seed=5)
    with PrefetchingSampler(CorrespondenceSampler(small_scene, CFG, seed=5), 20) as ahead:
        ahead.sample(0)
        ahead.sample(1)
        state = ahead.generator_state()   # what a checkpoint after step 2 keeps
        ahead.sample(2)
        ahead.set_generator_state(state)
        plain.sample(0)
        plain.sample(1)
        for step in (2, 3, 4):
            assert same_batch(ahead.sample(step), plain.sample(step)), step


def test_a_fit_with_and_without_the_draw_ahead_is_bit_identical(small_scene, small_cfg,
                                                                tmp_path):
    runs = []
    for prefetch in (False, True):
        cfg = dataclasses.replace(small_cfg, train=dataclasses.replace(
            small_cfg.train, iterations=25, pairs_per_batch=8, points_per_pair=64,
            curriculum_every=5, prefetch=prefetch))
        runs.append(fit(small_scene, cfg, tmp_path / str(prefetch), RunOptions(log=lambda m: None)))
    for (n, p), (_, q) in zip(runs[0].model.named_parameters(),
                              runs[1].model.named_parameters()):
        assert torch.equal(p, q), n
