"""The scene's own chained flow as supervision (train.chain_supervision)."""

import dataclasses

import numpy as np
import pytest

from ompp.common.options import RunOptions
from data_prep.chain_tracks import chain_tracks, grid_points, start_frames
from data_prep.prepare import prepare_scene
from data_prep.synthetic import texture
from ompp.config import with_fields
from ompp.fit.supervision import chain_supervision, merge
from ompp.fit.training import fit

SHIFT = (2.0, 1.0)
"""Pixels per frame (x, y) the translating video moves."""


@pytest.fixture(scope="module")
def translating_scene(small_cfg, tmp_path_factory):
    """A textured plane moving by SHIFT per frame: every chain's truth is known."""
    big = texture(np.random.default_rng(5), 200)
    frames = np.stack([big[60 - int(SHIFT[1]) * t: 112 - int(SHIFT[1]) * t,
                           40 - int(SHIFT[0]) * t: 136 - int(SHIFT[0]) * t]
                       for t in range(10)])
    return prepare_scene(frames, tmp_path_factory.mktemp("shift"), small_cfg.prep,
                         log=lambda m: None)


def test_start_frames_and_grid():
    assert start_frames(20, 8) == [0, 8, 16, 19]
    assert start_frames(17, 8) == [0, 8, 16]
    assert start_frames(1, 8) == [0]
    g = grid_points(40, 20, 10.0)
    assert g.shape == (8, 2) and g[:, 0].min() == 5 and g[:, 1].max() == 15
    with pytest.raises(ValueError, match="every >= 1"):
        start_frames(5, 0)


def test_chains_follow_the_motion_and_stay_cut(translating_scene):
    scene = translating_scene
    xy, vis = chain_tracks(scene, 8.0, 4)
    n = scene.n_frames
    starts = start_frames(n, 4)
    g = len(grid_points(*scene.size, 8.0))
    assert xy.shape == (len(starts) * g, n, 2) and vis.shape == (len(starts) * g, n)
    for k, s in enumerate(starts):
        rows = slice(k * g, (k + 1) * g)
        assert vis[rows, s].all()
        # visible frames form one run around the start frame: a cut chain never resumes
        v = vis[rows].astype(int)
        assert (np.abs(np.diff(v, axis=1)).sum(1) <= 2).all()
        t = np.arange(n)
        truth = xy[rows, s][:, None] + (t - s)[None, :, None] * np.array(SHIFT)
        err = np.linalg.norm(xy[rows] - truth, axis=2)[vis[rows]]
        assert np.median(err) < 0.5, np.median(err)
    # the plane moves right and down: points near the right and bottom edges leave it and
    # are cut before the end, the others reach it
    w, h = scene.size
    first = slice(0, g)
    assert vis[first, -1].mean() > 0.3
    leaving = (xy[first, 0, 0] + SHIFT[0] * (n - 1) > w - 1)
    assert leaving.any() and not vis[first][leaving, -1].any()


def test_chain_supervision_is_fitted(translating_scene, small_cfg):
    sup = chain_supervision(translating_scene, 40.0, 4)
    assert sup is not None and sup.visible.sum(1).min() >= 2
    both = merge(sup, None, sup)
    assert len(both.xy) == 2 * len(sup.xy) and merge(None) is None
    cfg = with_fields(small_cfg, {"train.chain_supervision": True, "train.chain_grid_px": 40.0,
                                  "train.chain_every": 4, "train.iterations": 80})
    logs = []
    res = fit(translating_scene, cfg, None, RunOptions(log=logs.append))
    assert any("chained-flow supervision" in m for m in logs)
    sup_err = [r.losses["pixel_supervised"] for r in res.history if
               "pixel_supervised" in r.losses]
    assert len(sup_err) == len(res.history)
    assert np.mean(sup_err[-10:]) < 0.5 * np.mean(sup_err[:10])
    off = fit(translating_scene, dataclasses.replace(cfg, train=dataclasses.replace(
        cfg.train, chain_supervision=False)), None, RunOptions(log=lambda m: None))
    assert not any("pixel_supervised" in r.losses for r in off.history)
