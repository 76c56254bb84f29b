"""A fit that diverges with finite losses is caught and brought back (ompp.fit.divergence)."""

import numpy as np
import torch

from ompp.common.options import RunOptions
from ompp.config import with_fields
from ompp.fit.divergence import DivergenceWatch
from ompp.fit.training import fit
from ompp.tracking.inference import track
from ompp.tracking.queries import grid_queries


def test_watch_tells_a_rise_from_noise():
    w = DivergenceWatch(window=4, factor=3.0, floor_px=1.0)
    for r in [5.0, 4.0, 3.0, 2.0, 2.0]:
        w.observe(r)
    assert w.best == 5.0 and w.improved() and w.best == 2.75
    for r in [3.0, 4.0, 5.0, 6.0]:       # up, but under 3 x 2.75
        w.observe(r)
        assert not w.diverged()
    w.observe(30.0)
    assert w.diverged() and not w.improved()
    w.restart()
    assert w.mean() is None and not w.diverged()
    low = DivergenceWatch(window=2, factor=3.0, floor_px=10.0)
    for r in [0.5, 0.5, 5.0, 5.0]:       # 10x the best, but below the floor
        low.observe(r)
    assert not low.diverged()


def _tracks_stay_bounded(model, cfg):
    """The diverged model carries points far off the frame and behind the camera; its
    tracks are still finite, bounded, and occluded wherever they say nothing."""
    w, h, n = model.cam.width, model.cam.height, model.n_frames
    q = grid_queries(0, (w, h), 100)
    with torch.no_grad():
        t_dst = torch.arange(n).repeat(len(q))
        raw_xy, raw_z = model.carry(torch.zeros(len(t_dst), dtype=torch.long),
                                    torch.as_tensor(q[:, 1:]).float().repeat_interleave(n, 0),
                                    t_dst)
    far = ((raw_xy[:, 0].abs() > 2 * w) | (raw_xy[:, 1].abs() > 2 * h) | (raw_z < 1e-2)
           | ~torch.isfinite(raw_xy).all(1)).view(len(q), n).numpy()
    far[:, 0] = False                      # the query frame keeps the query
    assert far.any(), (raw_xy.abs().max(), raw_z.min())           # the fault is there
    tracks, occ = track(model, q, cfg.inference)
    assert np.isfinite(tracks).all()
    assert (tracks[..., 0] >= -w).all() and (tracks[..., 0] <= 2 * w).all()
    assert (tracks[..., 1] >= -h).all() and (tracks[..., 1] <= 2 * h).all()
    off = ((tracks[..., 0] < -0.5) | (tracks[..., 0] > w - 0.5) | (tracks[..., 1] < -0.5)
           | (tracks[..., 1] > h - 0.5))
    assert occ[off].all()
    assert occ[far].all()


def _residuals(res) -> np.ndarray:
    return np.array([r.losses["pixel_flow"] for r in res.history])


def test_a_diverging_fit_returns_to_its_best_state(small_scene, small_cfg):
    # at this learning rate the tiny fit's flow residual climbs from about 4 px to
    # hundreds of thousands within 20 steps with every loss finite (the chained-flow
    # supervision holds it back: without it). 0.04 diverged so on an earlier install and
    # stayed under 7 px on a fresh one (numba 0.68.1, torch 2.14.1): twice it leaves margin
    # on both
    cfg = with_fields(small_cfg, {"train.lr_deform": 0.08, "train.iterations": 300,
                                  "train.chain_supervision": False})
    unwatched = fit(small_scene, with_fields(cfg, {"train.diverge_factor": 0.0}), None,
                    RunOptions(log=lambda m: None))
    r = _residuals(unwatched)
    assert r[-25:].mean() > 100 * r[:5].mean()
    _tracks_stay_bounded(unwatched.model, small_cfg)
    logs = []
    watched = fit(small_scene, cfg, None, RunOptions(log=logs.append))
    r = _residuals(watched)
    assert any("flow residual rose" in m for m in logs)
    assert r[-25:].mean() < r[:5].mean()
    assert watched.history[-1].total < watched.history[0].total
    # an ordinary fit is untouched by the watch
    calm = fit(small_scene, with_fields(small_cfg, {"train.iterations": 100}), None,
               RunOptions(log=logs.append))
    off = fit(small_scene, with_fields(small_cfg, {"train.iterations": 100,
                                                   "train.diverge_factor": 0.0}), None,
              RunOptions(log=lambda m: None))
    assert [h.total for h in calm.history] == [h.total for h in off.history]
