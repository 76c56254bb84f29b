"""One optimisation step: the batch's loss, its gradients (clipped), and the update, or
nothing when the loss or a gradient is not finite."""

from __future__ import annotations

from typing import Callable

import math

import torch

from ompp.config import TrackerConfig
from ompp.fit.objective import loss_terms
from ompp.fit.optimiser import Learner, grad_norm
from ompp.fit.records import StepRecord
from ompp.fit.sampler import Batch
from ompp.fit.strategies import FitStrategy


def take_step(learner: Learner, batch: Batch, cfg: TrackerConfig, step: int,
              observe: Callable[[Batch, torch.Tensor], None] | None = None,
              strategies: tuple[FitStrategy, ...] = ()) -> StepRecord | None:
    """Minimise the loss of ``batch`` by one step of the learner's optimiser (and its
    schedule), the gradient of the depth maps (when ``depth.optimise``) clipped to
    ``train.depth_grad_clip``, the finest grids left as they are during
    ``train.coarse_start``; each of ``strategies`` (``ompp.fit.strategies``) reweights the
    batch and edits the gradients in turn. Returns what the step did, or None, with the
    model untouched, when the loss or a gradient was not finite. ``observe(batch,
    errors)``, when given, gets the (N,) pixel errors of a step that was taken.

    The step reads the device once, for every number it records at once
    (``read_numbers``): the loss terms and the gradient norms, after the backward pass and
    before the update. A loss that is not finite goes through the backward pass too (the
    compiled CPU kernels read a NaN position at a valid node and pass its NaN on); its
    step is then not taken, and the next step's ``zero_grad`` drops its gradients."""
    tc = cfg.train
    model, opt, sched = learner
    terms = loss_terms(model, batch, cfg.loss, step, strategies)
    opt.zero_grad(set_to_none=True)
    terms.total.backward()
    if step < tc.coarse_start * tc.iterations:
        # no gradient, so Adam leaves them (and their moments) untouched until the end of
        # the coarse start
        for p in model.deform.finest_grids():
            p.grad = None
    grads = {"deform": grad_norm(model.deform.parameters())}
    for strategy in strategies:
        strategy.edit_gradients(model, step)
    if cfg.depth.optimise:
        grads["depth"] = torch.nn.utils.clip_grad_norm_([model.depth.maps], tc.depth_grad_clip)
    names = terms.present()
    numbers = read_numbers({**{n: getattr(terms, n) for n in names},
                            **{GRAD_PREFIX + k: v for k, v in grads.items()}})
    losses = {n: numbers[n] for n in names}
    grad_norms = {k: numbers[GRAD_PREFIX + k] for k in grads}
    if not math.isfinite(losses["total"]) or not all(map(math.isfinite, grad_norms.values())):
        return None
    lrs = {g["name"]: g["lr"] for g in opt.param_groups}
    opt.step()
    sched.step()
    if observe is not None:
        observe(batch, terms.point_error)
    n_flow, n_longterm, _ = batch.kind_counts()
    return StepRecord(step, losses, lrs, grad_norms, n_flow, n_longterm)


GRAD_PREFIX = "grad_norm:"
"""Gradient norms travel beside the loss terms in the one read under this prefix (no loss
term's name has a colon)."""


def read_numbers(values: dict[str, torch.Tensor]) -> dict[str, float]:
    """0-d tensors by name -> floats by name, read from the device in one copy."""
    read = torch.stack([v.detach().reshape(()).to(torch.float64)
                        for v in values.values()]).cpu().tolist()
    return dict(zip(values, read))
