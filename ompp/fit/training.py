"""Test-time optimisation of depth maps and deformation against flow and long-term pairs."""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from data_prep.scene import Scene
from ompp.fit.checkpoint import load_checkpoint, save_checkpoint
from ompp.config import (RUN_CONTROL_FIELDS, LossConfig, TrackerConfig, TrainConfig,
                         for_frames)
from ompp.fit.divergence import DivergenceWatch
from ompp.common.errors import FitError, FitInterrupted
from ompp.fit.losses import (depth_consistency, depth_gradient_l2, depth_prior_l1, hard_weights,
                         inlier_mask, longterm_weight, outlier_l1, pixel_l1, project_for_loss,
                         split_mean, weighted_mean)
from ompp.model.tracker import TrackerModel
from ompp.common.progress import Progress
from ompp.fit.recorder import NullRecorder
from ompp.fit.records import StepRecord
from ompp.fit.sampler import Batch, CorrespondenceSampler, residual_probe
from ompp.fit.supervision import SupervisionTracks, chain_supervision, merge
from ompp.common.units import REFERENCE_HEIGHT, scaled_threshold


@dataclass
class FitResult:
    model: TrackerModel
    history: list[StepRecord] = field(default_factory=list)
    seconds: float = 0.0
    resumed_from: int = 0


def loss_terms(model: TrackerModel, batch: Batch, lc: LossConfig, step: int
               ) -> dict[str, torch.Tensor]:
    """Every loss term of one batch plus ``total``; pure in the model's parameters.

    Flow and long-term correspondences are averaged apart and then weighted
    (``LossConfig.separate_means``); predictions behind or at the camera plane or off the
    frame leave the pixel and depth terms for the bounded ``outlier`` term
    (``LossConfig.mask_invalid``)."""
    use_depth = bool(lc.w_depth or lc.w_depth_prior or lc.w_depth_grad)
    if model.deform.impl == "fast":
        points, depth = _predict_batched(model, batch, use_depth)
    else:
        points = model.bound.denormalise(
            model.deform(model.lift(batch.t_src, batch.xy_src), batch.t_src, batch.t_dst))
        depth = _depth_terms_reference(model, batch) if use_depth else None
    cam = model.cam
    xy_pred, z_pred, valid, z_ok = project_for_loss(points, cam, lc)
    err = torch.where(valid, pixel_l1(xy_pred, batch.xy_dst), 0.0)
    keep = inlier_mask(err, batch.longterm & valid, step, lc) & valid
    w_long = longterm_weight(step, lc)
    weights = batch.weight * keep.float() * hard_weights(err, lc.hard_weight_max, valid)

    def combine(values: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        return split_mean(values, w, batch.longterm, w_long, lc.separate_means,
                          batch.supervised, lc.w_supervise)

    terms = {"pixel": combine(err, weights)}
    terms["pixel_flow"] = weighted_mean(err, weights * batch.flow.float()).detach()
    if bool(batch.longterm.any()):
        terms["pixel_longterm"] = weighted_mean(err, weights * batch.longterm.float()).detach()
    if batch.supervised is not None and bool(batch.supervised.any()):
        terms["pixel_supervised"] = weighted_mean(err, weights * batch.supervised.float()
                                                  ).detach()
    total = lc.w_pixel * terms["pixel"]
    d_dst = None
    if depth is not None:
        d_dst, d_prior, grad, grad_prior = depth
        # an occluded point's target pixel shows the occluder: its depth says nothing of it
        w_all = batch.weight * torch.where(batch.longterm, keep, True).float()
        terms["depth"] = combine(torch.where(z_ok, depth_consistency(z_pred, d_dst), 0.0),
                                 w_all * (batch.depth_ok & z_ok).float())
        terms["depth_prior"] = combine(depth_prior_l1(d_dst, d_prior), w_all)
        terms["depth_grad"] = combine(depth_gradient_l2(grad, grad_prior), w_all)
        total = (total + lc.w_depth * terms["depth"] + lc.w_depth_prior * terms["depth_prior"]
                 + lc.w_depth_grad * terms["depth_grad"])
    if lc.mask_invalid and lc.w_outlier:
        if d_dst is None:
            with torch.no_grad():
                d_dst = model.depth.sample(batch.t_dst, batch.xy_dst)
        out_w = batch.weight * (~valid).float()
        terms["outlier"] = (outlier_l1(points, batch.xy_dst, d_dst.detach(), cam) * out_w
                            ).sum() / batch.weight.sum().clamp(min=1e-12)
        terms["n_masked"] = (~valid).sum().float().detach()
        total = total + lc.w_outlier * terms["outlier"]
    terms["total"] = total
    return terms


def _depth_terms_reference(model: TrackerModel, batch: Batch):
    """Optimised and prior depth at the targets and their gradients, one lookup each."""
    d_dst = model.depth.sample(batch.t_dst, batch.xy_dst)
    return (d_dst, model.depth.sample_prior(batch.t_dst, batch.xy_dst),
            model.depth.gradients(batch.t_dst, batch.xy_dst),
            model.depth.gradients(batch.t_dst, batch.xy_dst, prior=True))


def _predict_batched(model: TrackerModel, batch: Batch, use_depth: bool):
    """The carried points and the depth terms' lookups, with every lookup of the optimised
    maps in one call (source depth, target depth and its two neighbours) and the prior's in
    another. Returns camera-space points (N, 3) in frames t_dst, and (d_dst, d_prior, grad,
    grad_prior) or None."""
    depth = model.depth
    if not use_depth:
        u = model.deform(model.lift(batch.t_src, batch.xy_src), batch.t_src, batch.t_dst)
        return model.bound.denormalise(u), None
    right, down = depth.neighbour_offsets(batch.xy_dst)
    t_dst = batch.t_dst
    d_src, d_dst, d_right, d_down = depth.sample_many(
        [(batch.t_src, batch.xy_src), (t_dst, batch.xy_dst), (t_dst, right), (t_dst, down)])
    with torch.no_grad():
        p_dst, p_right, p_down = depth.sample_many(
            [(t_dst, batch.xy_dst), (t_dst, right), (t_dst, down)], prior=True)
    u = model.deform(model.lift(batch.t_src, batch.xy_src, d_src), batch.t_src, batch.t_dst)
    grad = torch.stack([d_right - d_dst, d_down - d_dst], 1)
    grad_prior = torch.stack([p_right - p_dst, p_down - p_dst], 1)
    return model.bound.denormalise(u), (d_dst, p_dst, grad, grad_prior)


def grad_norm(params) -> float:
    """L2 norm of all gradients of ``params`` (those that have one)."""
    norms = [p.grad.detach().norm() for p in params if p.grad is not None]
    return float(torch.linalg.vector_norm(torch.stack(norms))) if norms else 0.0


def build_optimiser(model: TrackerModel, cfg: TrackerConfig):
    tc = cfg.train
    rates = _base_rates(cfg)
    groups = [{"params": list(model.deform.parameters()), "lr": rates[0], "name": "deform"}]
    if cfg.depth.optimise:
        groups.append({"params": [model.depth.maps], "lr": rates[1], "name": "depth"})
    # the fast path takes Adam's fused kernel (one pass per parameter instead of a dozen
    # elementwise operations); the reference keeps the default loop it was measured with
    opt = torch.optim.Adam(groups, fused=cfg.deform.impl == "fast" or None)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=tc.lr_step, gamma=tc.lr_gamma)
    return opt, sched


def _base_rates(cfg: TrackerConfig) -> list[float]:
    """The optimiser groups' initial learning rates, in ``build_optimiser``'s order."""
    return [cfg.train.lr_deform] + ([cfg.train.lr_depth] if cfg.depth.optimise else [])


def fit_fingerprint(cfg: TrackerConfig) -> str:
    """Identity of what a fit computes: every sub-config it reads, less the run-control
    fields (``RUN_CONTROL_FIELDS``: checkpoint and recovery settings)."""
    defaults = TrainConfig()
    steady = dataclasses.replace(cfg, train=dataclasses.replace(
        cfg.train, **{name: getattr(defaults, name) for name in RUN_CONTROL_FIELDS}))
    return steady.fingerprint("grids", "deform", "camera", "depth", "loss", "train")


@contextlib.contextmanager
def _stop_requests():
    """SIGINT and SIGTERM set a flag that the loop checks between steps, so that the fit
    stops on a step boundary with a checkpoint; a second signal stops at once. Only the
    main thread can take signals: elsewhere the flag stays unset."""
    flag = {"stop": None}
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum, frame):
        if flag["stop"] is not None:
            raise KeyboardInterrupt
        flag["stop"] = signal.Signals(signum).name

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield flag
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _copy_state(model, opt) -> tuple[dict, dict]:
    return ({k: v.detach().clone() for k, v in model.state_dict().items()},
            copy.deepcopy(opt.state_dict()))


def _restore(model, opt, state: tuple[dict, dict]) -> None:
    """Model and optimiser back to a state of ``_copy_state`` (which stays intact)."""
    model.load_state_dict(state[0])
    opt.load_state_dict(copy.deepcopy(state[1]))


def _scale_rates(opt, cfg: TrackerConfig, factor: float, steps_done: int) -> float:
    """Set each group's learning rate to ``factor`` x where the schedule has it after
    ``steps_done`` steps (the StepLR steps so far applied to the base rate)."""
    decay = cfg.train.lr_gamma ** (steps_done // cfg.train.lr_step)
    for g, base in zip(opt.param_groups, _base_rates(cfg)):
        g["lr"] = base * factor * decay
    return factor


def fit(scene: Scene, cfg: TrackerConfig, work_dir: str | Path | None = None,
        device: torch.device | str = "cpu", log: Callable[[str], None] = print,
        on_step: Callable[[int, StepRecord, TrackerModel], None] | None = None,
        recorder=None, supervision: SupervisionTracks | None = None) -> FitResult:
    """Optimise a fresh model on ``scene``; resumes from ``work_dir/checkpoint.pt`` when it
    holds a checkpoint made with the same settings. ``recorder`` (``ompp.viz.recording``) gets
    every step's scalars and, every ``cfg.log.every`` steps, a snapshot of the model.
    ``supervision``: tracks from another tracker, fitted as correspondences of their own
    (``train.supervise_pairs``, ``loss.w_supervise``).

    Checkpoints are written every ``checkpoint_every`` steps or ``checkpoint_seconds``,
    and on Ctrl-C / SIGTERM before ``FitInterrupted`` is raised. A step whose loss or
    gradient is not finite is skipped; ``rollback_after`` of them return the model to its
    last good state, ``max_bad_steps`` of them without ``rollback_every`` good steps between
    them end the fit with ``FitError``. A checkpoint
    that cannot be written (disk full) costs a warning, not the fit."""
    scaled = for_frames(cfg, scene.n_frames)
    if scaled is not cfg:
        cfg = scaled
        log(f"[fit] {scene.n_frames} frames: {cfg.train.iterations} steps (the budget of "
            "the preset's steps per frame)")
    tc = cfg.train
    recorder = recorder or NullRecorder()
    torch.manual_seed(tc.seed)
    device = torch.device(device)
    prior = torch.from_numpy(scene.depth())
    model = TrackerModel(prior, cfg, seed=tc.seed).to(device)
    opt, sched = build_optimiser(model, cfg)
    if tc.chain_supervision:
        chained = chain_supervision(scene, tc.chain_grid_px, tc.chain_every)
        log(f"[fit] chained-flow supervision: {0 if chained is None else len(chained.xy)} "
            "tracks")
    else:
        chained = None
    sampler = CorrespondenceSampler(scene, tc, seed=tc.seed,
                                    supervision=merge(supervision, chained))
    ckpt_path = Path(work_dir) / "checkpoint.pt" if work_dir else None
    if ckpt_path is not None:
        ckpt_path.parent.mkdir(parents=True, exist_ok=True)
    fp = fit_fingerprint(cfg) + ":" + scene.fingerprint()
    if supervision is not None:
        fp += ":supervised-" + supervision.fingerprint()
    history: list[StepRecord] = []
    start = 0
    if ckpt_path is not None:
        state = load_checkpoint(ckpt_path, fp, log)
        if state is not None:
            model.load_state_dict(state["model"])
            opt.load_state_dict(state["optimiser"])
            sched.load_state_dict(state["scheduler"])
            sampler.rng.bit_generator.state = state["rng"]
            history = [StepRecord.from_row(r) for r in state["history"]]
            start = state["step"]
            log(f"[fit] resumed from step {start}")
            if history and not isinstance(recorder, NullRecorder):
                recorder.replay_history(history)
                log(f"[fit] {len(history)} logged steps of the earlier run replayed into "
                    "the recording")

    def save(step: int) -> bool:
        if ckpt_path is None:
            return False
        try:
            save_checkpoint(ckpt_path, step, fp, model, opt, sched,
                            sampler.rng.bit_generator.state, [r.as_row() for r in history])
            return True
        except OSError as e:
            log(f"[fit] warning: checkpoint at step {step} not written ({e.strerror or e}); "
                "fitting goes on")
            return False

    t0 = time.perf_counter()
    last_save = time.monotonic()
    bad = clean = rollbacks = skipped = returns = 0
    good = _copy_state(model, opt)
    best = (start, good)
    watch = DivergenceWatch(tc.diverge_window, tc.diverge_factor, scaled_threshold(
        tc.diverge_floor_px, REFERENCE_HEIGHT, scene.size[1])) if tc.diverge_factor else None
    depth_params = [model.depth.maps] if cfg.depth.optimise else []
    probe = None   # the residual probe, drawn at the first snapshot
    with _stop_requests() as stop, Progress(tc.iterations, "fit", log, "step", start) as bar:
        for step in range(start, tc.iterations):
            batch = sampler.sample(step).to(device)
            terms = loss_terms(model, batch, cfg.loss, step)
            loss = terms["total"]
            opt.zero_grad(set_to_none=True)
            finite = bool(torch.isfinite(loss))
            if finite:
                loss.backward()
                if tc.deform_grad_clip > 0:
                    grads = {"deform": float(torch.nn.utils.clip_grad_norm_(
                        list(model.deform.parameters()), tc.deform_grad_clip))}
                else:
                    grads = {"deform": grad_norm(model.deform.parameters())}
                if depth_params:
                    grads["depth"] = float(torch.nn.utils.clip_grad_norm_(
                        depth_params, tc.depth_grad_clip))
                finite = all(np.isfinite(v) for v in grads.values())
            if not finite:
                bad += 1
                clean = 0
                skipped += 1
                opt.zero_grad(set_to_none=True)
                if bad >= tc.max_bad_steps:
                    raise FitError(f"loss or gradient was not finite at {bad} steps with "
                                   f"fewer than {tc.rollback_every} good steps between them "
                                   f"(last at step {step}, {rollbacks} rollback(s)): lower the "
                                   "learning rates or check the inputs")
                if bad % tc.rollback_after == 0:
                    _restore(model, opt, good)
                    rollbacks += 1
                    log(f"[fit] warning: {bad} non-finite steps in a row at step {step}: "
                        "back to the last good state")
                continue
            clean += 1
            if clean >= tc.rollback_every:
                # a rollback that is followed by a few good steps and then the same fault
                # must not reset the count: only a stretch of good steps does
                bad = 0
            lrs = {g["name"]: g["lr"] for g in opt.param_groups}
            opt.step()
            sched.step()
            row = StepRecord(step, {k: float(v.detach()) for k, v in terms.items()}, lrs, grads,
                             int(batch.flow.sum()), int(batch.longterm.sum()))
            history.append(row)
            if watch is not None:
                watch.observe(row.losses["pixel_flow"])
            if tc.rollback_every and (step + 1) % tc.rollback_every == 0:
                good = _copy_state(model, opt)
                if watch is not None and watch.improved():
                    best = (step + 1, good)
            if watch is not None and watch.diverged():
                good = best[1]
                _restore(model, opt, good)
                if returns >= tc.diverge_max_returns:
                    log(f"[fit] warning: diverged again after {returns} returns: the fit "
                        f"stops at step {step + 1} with the state of step {best[0]}")
                    break
                returns += 1
                factor = _scale_rates(opt, cfg, tc.diverge_lr_factor ** returns, step + 1)
                log(f"[fit] warning: the flow residual rose to {watch.mean():.1f} px at step "
                    f"{step + 1} from {watch.best:.1f} px: back to the state of step {best[0]}"
                    f", learning rates x{factor:g}")
                watch.restart()
            recorder.fit_step(row)
            if recorder.snapshot_due(step + 1, last=step == tc.iterations - 1):
                if probe is None:
                    probe = residual_probe(scene, recorder.cfg.residual_points, tc.seed)
                recorder.snapshot_model(step + 1, model, cfg.inference, probe)
            if on_step is not None:
                on_step(step, row, model)
            bar.update(1, loss=row.total, flow_px=row.losses["pixel_flow"])
            if stop["stop"] is not None:
                saved = save(step + 1)
                raise FitInterrupted(
                    f"{stop['stop']} at step {step + 1}/{tc.iterations}; " +
                    ("checkpoint saved: rerun the same command to resume" if saved else
                     "no checkpoint (no work folder, or it could not be written)"))
            due = ((tc.checkpoint_every and (step + 1) % tc.checkpoint_every == 0)
                   or (tc.checkpoint_seconds
                       and time.monotonic() - last_save >= tc.checkpoint_seconds))
            if due and step + 1 < tc.iterations:
                save(step + 1)
                last_save = time.monotonic()
    if skipped:
        log(f"[fit] {skipped} step(s) skipped for a non-finite loss or gradient, "
            f"{rollbacks} rollback(s)")
    save(tc.iterations)
    return FitResult(model, history, time.perf_counter() - t0, start)
