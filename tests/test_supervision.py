"""Tracks from another tracker as supervision (--supervise)."""

import dataclasses

import numpy as np
import pytest
import torch

from ompp.api import Tracks
from ompp.common.errors import OmppInputError
from ompp.evaluation.metrics import Truth, strided_queries, tapvid_metrics
from ompp.fit.losses import split_mean
from ompp.fit.supervision import draw_supervised, supervision_from_tracks
from ompp.fit.training import fit
from ompp.common.options import RunOptions
from ompp.run.pipeline import run_tracker
from ompp.tracking.inference import track


def test_tracks_become_working_pixel_correspondences_where_visible():
    t = np.array([[[10, 20], [30, 40], [-5, 0]],     # off the frame at t = 2
                  [[1, 1], [2, 2], [3, 3]]], float)
    occ = np.array([[False, False, False], [True, True, False]])   # track 2: one visible
    sup = supervision_from_tracks(t, occ, 3, (100, 50), (2.0, 2.0))
    assert len(sup.xy) == 1                               # track 2 is dropped: one frame
    assert np.allclose(sup.xy[0, :2], [[5, 10], [15, 20]]) and sup.visible.tolist() == [
        [True, True, False]]
    with pytest.raises(OmppInputError, match="expected 4 frames"):
        supervision_from_tracks(t, occ, 4, (100, 50), (1, 1))
    with pytest.raises(OmppInputError, match=r"expected tracks \(Q, T, 2\)"):
        supervision_from_tracks(t[..., 0], occ, 3, (100, 50), (1, 1))
    with pytest.raises(OmppInputError, match="no track is visible in two frames"):
        supervision_from_tracks(t, np.ones_like(occ), 3, (100, 50), (1, 1))


def test_drawn_pairs_are_visible_in_both_frames():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 50, (40, 6, 2)).astype(np.float32)
    vis = rng.random((40, 6)) < 0.5
    sup = supervision_from_tracks(xy, ~vis, 6, (51, 51), (1, 1))
    for _ in range(50):
        i, a, j, b = draw_supervised(sup, 1, 5, 8, rng)
        assert 1 <= i < 5 and 1 <= j < 5 and i != j and len(a) <= 8
        rows = [np.flatnonzero((sup.xy[:, i] == p).all(1))[0] for p in a]
        assert sup.visible[rows, i].all() and sup.visible[rows, j].all()
        assert np.array_equal(sup.xy[rows, j], b)
    assert draw_supervised(sup, 2, 3, 8, rng) is None    # one frame: no pair


def test_supervised_part_has_its_own_share():
    v = torch.tensor([1.0, 3.0, 10.0, 20.0])
    w = torch.ones(4)
    long = torch.tensor([False, False, True, False])
    sup = torch.tensor([False, False, False, True])
    # flow mean 2, long-term 10 x 0.5, supervised 20 x 0.1
    assert float(split_mean(v, w, long, 0.5, True, (sup, 0.1))) == pytest.approx(2 + 5 + 2)
    assert float(split_mean(v, w, long, 0.5, True, (None, 0.1))) == pytest.approx(
        float(split_mean(v, w, long, 0.5, True)))
    pooled = float(split_mean(v, w, long, 0.5, False, (sup, 0.1)))
    assert pooled == pytest.approx((1 + 3 + 5 + 2) / (1 + 1 + 0.5 + 0.1))


def short(cfg, steps):
    return dataclasses.replace(cfg, train=dataclasses.replace(
        cfg.train, iterations=steps, pairs_per_batch=8, points_per_pair=128,
        curriculum_every=10, supervise_pairs=8, supervise_points=64,
        chain_supervision=False))   # these tests measure the given tracks alone


def test_true_tracks_as_supervision_improve_the_fit_and_noisy_ones_do_not_break_it(
        small_scene, small_video, small_cfg):
    cfg = short(small_cfg, 120)
    q, gt, gt_occ = strided_queries(small_video.points, small_video.occluded)

    def score(sup):
        res = fit(small_scene, cfg, None, RunOptions(log=lambda m: None), sup)
        tracks, occ = track(res.model, q, cfg.inference)
        return tapvid_metrics(Truth(q, gt, gt_occ, 96, 72),
                              tracks, occ, "strided")["delta_avg"], res

    plain, _ = score(None)
    truth = supervision_from_tracks(small_video.points, small_video.occluded,
                                    small_scene.n_frames, (96, 72), (1, 1))
    good, res = score(truth)
    assert "pixel_supervised" in res.history[-1].losses
    assert good > plain + 5, (good, plain)
    noisy_xy = small_video.points + np.random.default_rng(0).normal(0, 4, small_video.points.shape)
    noisy = supervision_from_tracks(noisy_xy, small_video.occluded, small_scene.n_frames,
                                    (96, 72), (1, 1))
    rough, res_noisy = score(noisy)
    assert np.isfinite(rough) and rough > plain - 10, (rough, plain)
    # the fit cannot follow noise: its supervised error stays near the noise's size
    assert res_noisy.history[-1].losses["pixel_supervised"] > res.history[-1].losses[
        "pixel_supervised"]


def test_ompps_own_tracks_supervise_a_second_run(small_video, small_cfg, tmp_path):
    cfg = short(small_cfg, 40)
    q = np.array([[0, 20.0, 20.0], [3, 50.0, 40.0]])
    first = run_tracker(small_video.frames, q, cfg, tmp_path / "a", RunOptions(log=lambda m: None))
    grid = Tracks(first.tracks, first.occluded, first.queries)
    logs = []
    second = run_tracker(small_video.frames, q, cfg, tmp_path / "b",
                         RunOptions(log=logs.append, supervise=grid))
    assert any("supervision: 2 tracks" in m for m in logs)
    assert second.tracks.shape == first.tracks.shape
    # another fit (the supervision is part of its fingerprint), not the first one resumed
    again = run_tracker(small_video.frames, q, cfg, tmp_path / "a",
                        RunOptions(log=logs.append, supervise=grid))
    assert again.fit.resumed_from == 0


def test_supervision_of_the_wrong_length_fails_before_preparation(small_video, small_cfg,
                                                                  tmp_path):
    t = Tracks(np.zeros((2, 5, 2), np.float32), np.zeros((2, 5), bool), np.zeros((2, 3)))
    with pytest.raises(OmppInputError, match="expected 12 frames"):
        run_tracker(small_video.frames, np.array([[0, 1.0, 1.0]]), small_cfg, tmp_path / "w",
                    RunOptions(log=lambda m: None, supervise=t))
    assert not (tmp_path / "w").exists()
