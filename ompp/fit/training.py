"""The fit: test-time optimisation of the depth maps and the deformation against a
scene's flow and long-term correspondences. The loop is here; its pieces are modules of
their own: the batch's objective (``objective``), one step (``step``), the optimiser
(``optimiser``), resuming (``resume``), checkpoints (``checkpoint``), recovery from bad
steps (``recovery``) and stopping on a signal (``stop``)."""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import torch

from data_prep.scene import Scene
from ompp.common.errors import FitInterrupted
from ompp.common.options import RunOptions, legacy_options
from ompp.common.progress import Progress
from ompp.config import TrackerConfig, budget_line, for_frames
from ompp.fit.checkpoint import Checkpointer
from ompp.fit.optimiser import Learner, build_optimiser
from ompp.fit.recorder import NullRecorder
from ompp.fit.records import StepRecord
from ompp.fit.recovery import Recovery
from ompp.fit.resume import fit_fingerprint, resume
from ompp.fit.prefetch import PrefetchingSampler
from ompp.fit.sampler import CorrespondenceSampler, residual_probe
from ompp.fit.step import take_step
from ompp.fit.stop import stop_requests
from ompp.fit.strategies import fingerprint as strategy_fingerprint, from_config
from ompp.fit.supervision import SupervisionTracks, chain_supervision, merge
from ompp.model.backend import choose_backend
from ompp.model.tracker import TrackerModel


@dataclass
class FitResult:
    model: TrackerModel
    history: list[StepRecord] = field(default_factory=list)
    seconds: float = 0.0
    resumed_from: int = 0


def fit(scene: Scene, cfg: TrackerConfig, work_dir: str | Path | None = None,
        options: RunOptions | None = None, supervision: SupervisionTracks | None = None,
        **legacy) -> FitResult:
    """Optimise a fresh model on ``scene``; resumes from ``work_dir/checkpoint.pt`` when it
    holds a checkpoint made with the same settings. From ``options`` (``RunOptions``) the fit
    takes ``device``, ``log``, ``strategies`` (``ompp.fit.strategies``), ``on_step``
    (called as ``on_step(step, record, model)`` after each step) and ``recorder``
    (``ompp.viz.recording``), which gets every step's scalars and, every ``cfg.log.every``
    steps, a snapshot of the model. ``supervision``: tracks from another tracker, fitted as
    correspondences of their own (``train.supervise_pairs``, ``loss.w_supervise``). The
    keywords ``device``, ``log``, ``on_step`` and ``recorder`` that earlier releases took
    one by one still work, with a DeprecationWarning.

    Checkpoints are written every ``checkpoint_every`` steps or ``checkpoint_seconds``,
    and on Ctrl-C / SIGTERM before ``FitInterrupted`` is raised. A step whose loss or
    gradient is not finite is skipped; ``rollback_after`` of them return the model to its
    last good state, ``max_bad_steps`` of them without ``rollback_every`` good steps between
    them end the fit with ``FitError``. A checkpoint
    that cannot be written (disk full) costs a warning, not the fit."""
    opts = legacy_options(options, legacy, "fit")
    log, on_step = opts.log, opts.on_step
    scaled = for_frames(cfg, scene.n_frames)
    if scaled is not cfg:
        log(f"[fit] {budget_line(cfg.train, scene.n_frames)}")
        cfg = scaled
    tc = cfg.train
    recorder = opts.recorder or NullRecorder()
    torch.manual_seed(tc.seed)
    device = torch.device(opts.device)
    # the one choice of the code that computes the model, for this config on this device
    backend = choose_backend(cfg.deform, device)
    log(f"[fit] backend: {backend.name} on {device.type}")
    recorder.backend(backend.name)
    model = TrackerModel(torch.from_numpy(scene.depth()), cfg, seed=tc.seed,
                         backend=backend).to(device)
    opt, sched = build_optimiser(model, cfg)
    learner = Learner(model, opt, sched)
    sampler = _sampler(scene, cfg, supervision, log)
    strategies = from_config(cfg) + opts.strategies
    fp = fit_fingerprint(cfg) + ":" + scene.fingerprint() + strategy_fingerprint(opts.strategies)
    if supervision is not None:
        fp += ":supervised-" + supervision.fingerprint()
    ckpt = Path(work_dir) / "checkpoint.pt" if work_dir else None
    start, history = resume(ckpt, fp, learner, sampler, log)
    if history and not isinstance(recorder, NullRecorder):
        recorder.replay_history(history)
        log(f"[fit] {len(history)} logged steps of the earlier run replayed into the "
            "recording")

    t0 = time.perf_counter()
    # made after resuming, so that its clock for checkpoint_seconds starts with the steps
    saver = Checkpointer(ckpt, fp, tc.checkpoint_every, tc.checkpoint_seconds, log)

    # made after resuming: the draws ahead start from the resumed generator
    source = PrefetchingSampler(sampler, tc.iterations) if tc.prefetch else sampler

    def save(steps_done: int) -> bool:
        return saver.save(steps_done, learner, source, history)

    recovery = Recovery(model, opt, cfg, scene.size[1], start, log)
    probe = None   # the residual probe, drawn at the first snapshot
    try:
        with stop_requests() as stop, Progress(tc.iterations, "fit", log, "step", start) as bar:
            for step in range(start, tc.iterations):
                row = take_step(learner, source.sample(step).to(device), cfg, step,
                                functools.partial(sampler.observe, step),
                                strategies)
                if row is None:
                    recovery.bad_step(step)
                    continue
                history.append(row)
                if recovery.good_step(row):
                    break
                recorder.fit_step(row)
                if recorder.snapshot_due(step + 1, last=step == tc.iterations - 1):
                    if probe is None:
                        probe = residual_probe(scene, recorder.cfg.residual_points, tc.seed)
                    recorder.snapshot_model(step + 1, model, cfg.inference, probe)
                if on_step is not None:
                    on_step(step, row, model)
                bar.update(1, loss=row.total, flow_px=row.pixel_flow)
                if stop["stop"] is not None:
                    saved = save(step + 1)
                    raise FitInterrupted(
                        f"{stop['stop']} at step {step + 1}/{tc.iterations}; " +
                        ("checkpoint saved: rerun the same command to resume" if saved else
                         "no checkpoint (no work folder, or it could not be written)"))
                if saver.due(step + 1) and step + 1 < tc.iterations:
                    save(step + 1)
    finally:
        if source is not sampler:
            source.close()
    if (line := recovery.summary()) is not None:
        log(line)
    save(tc.iterations)
    return FitResult(model, history, time.perf_counter() - t0, start)


def _sampler(scene: Scene, cfg: TrackerConfig, supervision: SupervisionTracks | None,
             log: Callable[[str], None]) -> CorrespondenceSampler:
    """The fit's correspondence sampler, with the other tracker's tracks and, with
    ``train.chain_supervision``, the scene's own chained flow as supervision."""
    tc = cfg.train
    chained = None
    if tc.chain_supervision:
        chained = chain_supervision(scene, tc.chain_grid_px, tc.chain_every)
        log(f"[fit] chained-flow supervision: {0 if chained is None else len(chained.xy)} "
            "tracks")
    return CorrespondenceSampler(scene, tc, seed=tc.seed, supervision=merge(supervision, chained))


__all__ = ["FitResult", "fit"]
