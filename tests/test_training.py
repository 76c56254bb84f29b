import dataclasses

import numpy as np
import pytest
import torch

from ompp.common.options import RunOptions
from ompp.common.errors import FitError
from ompp.config import with_ablation
from ompp.evaluation.metrics import Truth, strided_queries, tapvid_metrics
from ompp.fit.training import fit
from ompp.tracking.inference import track


def short(cfg, iterations):
    return dataclasses.replace(cfg, train=dataclasses.replace(
        cfg.train, iterations=iterations, pairs_per_batch=8, points_per_pair=128,
        curriculum_every=10, checkpoint_every=20))


def zero_motion(q, n_frames):
    return np.repeat(q[:, None, 1:], n_frames, axis=1), np.zeros((len(q), n_frames), bool)


def test_short_fit_learns_and_beats_zero_motion(small_scene, small_video, small_cfg, tmp_path):
    cfg = short(small_cfg, 200)
    res = fit(small_scene, cfg, tmp_path, RunOptions(log=lambda m: None))
    loss = [h.losses["pixel_flow"] for h in res.history]
    assert np.mean(loss[-20:]) < 0.5 * np.mean(loss[:20])
    q, gt, gt_occ = strided_queries(small_video.points, small_video.occluded)
    tracks, occ = track(res.model, q, cfg.inference)
    ours = tapvid_metrics(Truth(q, gt, gt_occ, 96, 72), tracks, occ, "strided")
    zt, zo = zero_motion(q, small_scene.n_frames)
    base = tapvid_metrics(Truth(q, gt, gt_occ, 96, 72), zt, zo, "strided")
    assert ours["delta_avg"] > base["delta_avg"] + 10, (ours, base)


def test_fit_resumes_from_checkpoint(small_scene, small_cfg, tmp_path):
    cfg = short(small_cfg, 40)
    full = fit(small_scene, cfg, tmp_path / "a", RunOptions(log=lambda m: None))
    part = fit(small_scene, short(small_cfg, 40), tmp_path / "b", RunOptions(log=lambda m: None))
    # a finished run leaves its last checkpoint; rerunning loads it instead of refitting
    ck = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)
    assert ck["step"] == 40
    logs = []
    again = fit(small_scene, cfg, tmp_path / "b", RunOptions(log=logs.append))
    assert again.resumed_from == 40 and any("resumed" in m for m in logs)
    for (n, p), (_, p2) in zip(full.model.named_parameters(), part.model.named_parameters()):
        assert torch.allclose(p, p2), n  # same seed, same result


def test_interrupted_fit_continues_identically(small_scene, small_cfg, tmp_path):
    cfg = short(small_cfg, 40)
    ref = fit(small_scene, cfg, tmp_path / "ref", RunOptions(log=lambda m: None))

    class Crash(Exception):
        pass

    def crash(step, row, model):
        if step == 29:
            raise Crash

    with pytest.raises(Crash):
        fit(small_scene, cfg, tmp_path / "run", RunOptions(log=lambda m: None, on_step=crash))
    res = fit(small_scene, cfg, tmp_path / "run", RunOptions(log=lambda m: None))
    assert res.resumed_from == 20
    for (n, p), (_, p2) in zip(ref.model.named_parameters(), res.model.named_parameters()):
        assert torch.allclose(p, p2, atol=1e-6), n


def test_non_finite_loss_stops_with_an_error(small_scene, small_cfg, tmp_path):
    """Long-term matches holding NaN (a scene file that loads but holds garbage; a NaN
    learning rate is refused by the config now) make every step non-finite: the fit stops
    with an error."""
    import shutil

    from data_prep.scene import Scene
    root = tmp_path / "scene"
    shutil.copytree(small_scene.root, root)
    with np.load(root / "matches.npz") as z:
        arrays = dict(z)
    assert len(arrays["xy"]) > 0
    arrays["xy"][:] = np.nan
    np.savez(root / "matches.npz", **arrays)
    cfg = dataclasses.replace(small_cfg, train=dataclasses.replace(
        small_cfg.train, max_bad_steps=3, iterations=20))
    with pytest.raises(FitError, match="not finite"):
        fit(Scene(root), cfg, None, RunOptions(log=lambda m: None))


@pytest.mark.parametrize("ablation", ["no-depth", "no-longterm", "no-cadex"])
def test_ablations_run(small_scene, small_cfg, ablation):
    cfg = short(with_ablation(small_cfg, ablation), 5)
    res = fit(small_scene, cfg, None, RunOptions(log=lambda m: None))
    assert len(res.history) == 5
    if ablation == "no-depth":
        assert not res.model.depth.maps.requires_grad and "depth" not in res.history[0].losses
    if ablation == "no-longterm":
        assert all(h.n_longterm == 0 for h in res.history)


def test_deformation_gradients_are_clipped_when_asked(small_scene, small_cfg):
    from ompp.fit.strategies import ClipDeformGradient
    clip = 1e-3
    cfg = short(small_cfg, 3)
    seen = []

    def check(step, row, model):
        grads = [p.grad for p in model.deform.parameters() if p.grad is not None]
        seen.append((row.grad_norms["deform"], float(torch.linalg.vector_norm(
            torch.stack([torch.linalg.vector_norm(g) for g in grads])))))

    fit(small_scene, cfg, None, RunOptions(log=lambda m: None, on_step=check,
                                           strategies=(ClipDeformGradient(clip),)))
    assert len(seen) == 3
    for before, after in seen:
        assert before > clip and after <= clip * 1.01, (before, after)


@pytest.mark.parametrize("field, value, strategy", [
    ("train.deform_grad_clip", 1e-3, "ClipDeformGradient"),
    ("loss.hard_weight_max", 4.0, "HardExampleWeights"),
    ("loss.flow_outlier_factor", 1.5, "FarFlowOutliers")])
def test_a_deprecated_field_fits_as_its_strategy(small_scene, small_cfg, field, value,
                                                  strategy):
    from ompp.config import with_fields
    from ompp.fit import strategies
    cfg = with_fields(short(small_cfg, 4), {"loss.longterm_outlier_step": 0})
    with pytest.warns(DeprecationWarning, match=field.replace(".", r"\.") + ".*removed in"):
        old = fit(small_scene, with_fields(cfg, {field: value}), None,
                  RunOptions(log=lambda m: None))
    new = fit(small_scene, cfg, None, RunOptions(
        log=lambda m: None, strategies=(getattr(strategies, strategy)(value),)))
    plain = fit(small_scene, cfg, None, RunOptions(log=lambda m: None))
    assert [h.total for h in old.history] == [h.total for h in new.history]
    # the strategy changed the fit (else the equality above says nothing)
    assert [h.total for h in plain.history] != [h.total for h in new.history]


def test_strategies_that_are_not_strategies_are_refused():
    from ompp.common.errors import OmppInputError
    with pytest.raises(OmppInputError, match="strategies: expected .*found int"):
        RunOptions(strategies=(3,))


def test_the_keywords_of_earlier_releases_still_fit_the_same(small_scene, small_cfg):
    cfg = short(small_cfg, 10)
    new = fit(small_scene, cfg, None, RunOptions(log=lambda m: None))
    with pytest.warns(DeprecationWarning, match=r"options=RunOptions\(log=...\)"):
        old = fit(small_scene, cfg, None, log=lambda m: None)
    assert [h.total for h in old.history] == [h.total for h in new.history]
    with pytest.raises(TypeError, match=r"unexpected keyword arguments \['bogus'\]"):
        fit(small_scene, cfg, None, bogus=1)


def test_a_coarse_start_holds_the_finest_grids_then_fits_them(small_scene, small_cfg):
    cfg = short(small_cfg, 6)
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, coarse_start=0.5))
    seen = []

    def record(step, row, model):
        seen.append([p.detach().clone() for p in model.deform.finest_grids()]
                    + [model.deform.temporal.grids[0].detach().clone()])

    fit(small_scene, cfg, None, RunOptions(log=lambda m: None, on_step=record))
    assert len(seen) == 6
    first, held, after = seen[0], seen[2], seen[-1]
    # steps 0-2 leave the finest grids at their start while the coarsest one moves
    assert all(torch.equal(a, b) for a, b in zip(first[:-1], held[:-1]))
    assert not torch.equal(first[-1], held[-1])
    # from step 3 the finest grids learn too
    assert all(not torch.equal(a, b) for a, b in zip(held[:-1], after[:-1]))


def test_the_fit_names_its_backend_and_resumes_across_backends(small_scene, small_cfg,
                                                              tmp_path, monkeypatch):
    from ompp.model.backend import choose_backend
    from ompp.run.environment import backend_settings
    logs = []
    first = fit(small_scene, short(small_cfg, 20), tmp_path, RunOptions(log=logs.append))
    name = choose_backend(small_cfg.deform).name
    assert first.model.backend.name == name and f"[fit] backend: {name} on cpu" in logs
    # OMPP_NUMBA=0 at the start of a run is the field it stands for, and the run says so;
    # the backend is not part of what the fit computes, so its checkpoint resumes
    monkeypatch.setenv("OMPP_NUMBA", "0")
    logs = []
    cfg = backend_settings(short(small_cfg, 20), logs.append)
    assert cfg.deform.kernels == "torch"
    assert logs == ["[config] deform.kernels=torch (from OMPP_NUMBA)"]
    again = fit(small_scene, cfg, tmp_path, RunOptions(log=logs.append))
    assert again.resumed_from == 20 and again.model.backend.name == "fast/torch"
    assert "[fit] backend: fast/torch on cpu" in logs
