import dataclasses

import pytest

from ompp.config import ABLATIONS, PRESETS, preset, with_ablation
from ompp.errors import OmppInputError


def test_presets_are_frozen_and_named():
    for name in PRESETS:
        cfg = preset(name)
        assert cfg.name == name
        with pytest.raises(dataclasses.FrozenInstanceError):
            cfg.train.iterations = 1


def test_paper_preset_holds_the_release_values():
    cfg = preset("paper")
    assert (cfg.train.iterations, cfg.train.pairs_per_batch, cfg.train.points_per_pair) == (22000, 96, 1024)
    assert (cfg.train.lr_deform, cfg.train.lr_depth, cfg.train.lr_step) == (3e-3, 5e-3, 5000)
    assert cfg.grids.temporal_multipliers == (1, 5, 13) and cfg.grids.spatial_resolutions == (12, 96)
    assert cfg.deform.n_blocks == 6 and cfg.deform.hidden == (56, 28) and cfg.deform.n_control == 4
    assert cfg.camera.fov_deg == 40 and cfg.depth.map_scale == 0.3 and cfg.inference.eps_d == 0.02


def test_ablations():
    base = preset("cpu")
    nd = with_ablation(base, "no-depth")
    assert not nd.depth.optimise and nd.loss.w_depth == 0 and nd.loss.w_depth_grad == 0
    assert with_ablation(base, "no-longterm").train.longterm_fraction == 0
    assert with_ablation(base, "no-cadex").deform.block == "affine"
    assert with_ablation(base, "full") == base
    assert len({with_ablation(base, a).fingerprint() for a in ABLATIONS}) == len(ABLATIONS)


def test_unknown_names_are_errors():
    with pytest.raises(OmppInputError, match="unknown preset 'gpu'"):
        preset("gpu")
    with pytest.raises(OmppInputError, match="unknown ablation"):
        with_ablation(preset("cpu"), "no-flow")
