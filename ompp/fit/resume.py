"""Resuming a fit: the identity of what a fit computes, and a fit brought back to the last
checkpoint made with that identity."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Callable

from ompp.config import BACKEND_FIELDS, RUN_CONTROL_FIELDS, TrackerConfig, TrainConfig
from ompp.fit.checkpoint import load_checkpoint
from ompp.fit.optimiser import Learner
from ompp.fit.records import StepRecord


def fit_fingerprint(cfg: TrackerConfig) -> str:
    """Identity of what a fit computes: every sub-config it reads, less the run-control
    fields (``RUN_CONTROL_FIELDS``: checkpoint and recovery settings)."""
    defaults = TrainConfig()
    steady = dataclasses.replace(cfg, train=dataclasses.replace(
        cfg.train, **{name: getattr(defaults, name) for name in RUN_CONTROL_FIELDS}))
    return steady.fingerprint("grids", "deform", "camera", "depth", "loss", "train",
                              leave_out={"deform": BACKEND_FIELDS})


def resume(path: Path | None, fingerprint: str, learner: Learner, sampler,
           log: Callable[[str], None]) -> tuple[int, list[StepRecord]]:
    """Load the checkpoint at ``path`` made with ``fingerprint`` into the learner (model,
    optimiser, schedule) and the sampler's generator; returns the steps it had done and
    their history ((0, []) with no work folder or no such checkpoint)."""
    state = load_checkpoint(path, fingerprint, log) if path is not None else None
    if state is None:
        return 0, []
    model, optimiser, scheduler = learner
    model.load_state_dict(state["model"])
    optimiser.load_state_dict(state["optimiser"])
    scheduler.load_state_dict(state["scheduler"])
    sampler.set_generator_state(state["rng"])
    log(f"[fit] resumed from step {state['step']}")
    return state["step"], [StepRecord.from_row(r) for r in state["history"]]
