"""The optimiser of a fit: Adam over the deformation (and the depth maps when they are
optimised) with a StepLR schedule, and the learning rates it has at a given step."""

from __future__ import annotations

from typing import NamedTuple

import torch

from ompp.config import TrackerConfig
from ompp.model.tracker import TrackerModel


def grad_norm(params) -> torch.Tensor:
    """0-d tensor: the L2 norm of all gradients of ``params`` (those that have one; 0 when
    none has), left on the device (reading it is the caller's one host read)."""
    norms = [p.grad.detach().norm() for p in params if p.grad is not None]
    return torch.linalg.vector_norm(torch.stack(norms)) if norms else torch.zeros(())


class Learner(NamedTuple):
    """What a fit's steps change and its checkpoints keep: the model, its optimiser and
    the optimiser's learning-rate schedule."""
    model: TrackerModel
    optimiser: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LRScheduler


def build_optimiser(model: TrackerModel, cfg: TrackerConfig):
    """Adam over ``model`` with the preset's rates and its StepLR schedule, as
    ``(optimiser, scheduler)``."""
    tc = cfg.train
    rates = base_rates(cfg)
    groups = [{"params": list(model.deform.parameters()), "lr": rates[0], "name": "deform"}]
    if cfg.depth.optimise:
        groups.append({"params": [model.depth.maps], "lr": rates[1], "name": "depth"})
    opt = torch.optim.Adam(groups, fused=model.backend.fused_optimiser or None)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=tc.lr_step, gamma=tc.lr_gamma)
    return opt, sched


def base_rates(cfg: TrackerConfig) -> list[float]:
    """The optimiser groups' initial learning rates, in ``build_optimiser``'s order."""
    return [cfg.train.lr_deform] + ([cfg.train.lr_depth] if cfg.depth.optimise else [])


def scale_rates(opt, cfg: TrackerConfig, factor: float, steps_done: int) -> float:
    """Set each group's learning rate to ``factor`` x where the schedule has it after
    ``steps_done`` steps (the StepLR steps so far applied to the base rate)."""
    decay = cfg.train.lr_gamma ** (steps_done // cfg.train.lr_step)
    for g, base in zip(opt.param_groups, base_rates(cfg)):
        g["lr"] = base * factor * decay
    return factor
