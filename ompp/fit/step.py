"""One optimisation step: the batch's loss, its gradients (clipped), and the update, or
nothing when the loss or a gradient is not finite."""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from ompp.config import TrackerConfig
from ompp.fit.objective import loss_terms
from ompp.fit.optimiser import Learner, grad_norm
from ompp.fit.records import StepRecord
from ompp.fit.sampler import Batch


def take_step(learner: Learner, batch: Batch, cfg: TrackerConfig, step: int,
              depth_params: list, observe: Callable[[Batch, torch.Tensor], None] | None = None
              ) -> StepRecord | None:
    """Minimise the loss of ``batch`` by one step of the learner's optimiser (and its
    schedule), the gradient
    of the deformation clipped to ``train.deform_grad_clip`` (when above 0) and that of
    ``depth_params`` to ``train.depth_grad_clip``, the finest grids left as they are
    during ``train.coarse_start``. Returns what the step did, or None, with
    the model untouched, when the loss or a gradient was not finite. ``observe(batch,
    errors)``, when given, gets the (N,) pixel errors of a step that was taken."""
    tc = cfg.train
    model, opt, sched = learner
    terms = loss_terms(model, batch, cfg.loss, step)
    opt.zero_grad(set_to_none=True)
    if not bool(torch.isfinite(terms.total)):
        return None
    terms.total.backward()
    if step < tc.coarse_start * tc.iterations:
        # no gradient, so Adam leaves them (and their moments) untouched until the end of
        # the coarse start
        for p in model.deform.finest_grids():
            p.grad = None
    if tc.deform_grad_clip > 0:
        grads = {"deform": float(torch.nn.utils.clip_grad_norm_(
            list(model.deform.parameters()), tc.deform_grad_clip))}
    else:
        grads = {"deform": grad_norm(model.deform.parameters())}
    if depth_params:
        grads["depth"] = float(torch.nn.utils.clip_grad_norm_(depth_params, tc.depth_grad_clip))
    if not all(np.isfinite(v) for v in grads.values()):
        return None
    lrs = {g["name"]: g["lr"] for g in opt.param_groups}
    opt.step()
    sched.step()
    if observe is not None:
        observe(batch, terms.point_error)
    return StepRecord(step, terms.as_floats(), lrs, grads, int(batch.flow.sum()),
                      int(batch.longterm.sum()))
