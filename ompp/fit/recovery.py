"""What a fit does when a step goes wrong: a non-finite loss or gradient skips the step,
several in a row return the model to its last good state, too many end the fit; a fit that
diverges with finite losses (``ompp.fit.divergence``) goes back to its best kept state
with smaller learning rates."""

from __future__ import annotations

import copy
from typing import Callable

from ompp.common.errors import FitError
from ompp.common.units import REFERENCE_HEIGHT, scaled_threshold
from ompp.config import TrackerConfig
from ompp.fit.divergence import DivergenceWatch
from ompp.fit.optimiser import scale_rates
from ompp.fit.records import StepRecord


def copy_state(model, opt) -> tuple[dict, dict]:
    """The model's and the optimiser's state, copied (so that later steps leave it as is)."""
    return ({k: v.detach().clone() for k, v in model.state_dict().items()},
            copy.deepcopy(opt.state_dict()))


def restore(model, opt, state: tuple[dict, dict]) -> None:
    """Model and optimiser back to a state of ``copy_state`` (which stays intact)."""
    model.load_state_dict(state[0])
    opt.load_state_dict(copy.deepcopy(state[1]))


class Recovery:
    """The counts and kept states of one fit's recovery, from step ``start`` of a model
    and optimiser fitted at frame height ``height`` (which scales the divergence floor).
    The fit calls ``bad_step`` for a step it skipped and ``good_step`` for one it took."""

    def __init__(self, model, opt, cfg: TrackerConfig, height: int, start: int,
                 log: Callable[[str], None]):
        tc = cfg.train
        self.model, self.opt, self.cfg, self.log = model, opt, cfg, log
        self.bad = self.clean = self.rollbacks = self.skipped = self.returns = 0
        self.good = copy_state(model, opt)
        self.best = (start, self.good)
        self.watch = DivergenceWatch(tc.diverge_window, tc.diverge_factor, scaled_threshold(
            tc.diverge_floor_px, REFERENCE_HEIGHT, height)) if tc.diverge_factor else None

    def bad_step(self, step: int) -> None:
        """Step ``step`` had a non-finite loss or gradient: count it, roll back after
        ``rollback_after`` of them, and raise ``FitError`` at ``max_bad_steps`` without
        ``rollback_every`` good steps between them."""
        tc = self.cfg.train
        self.bad += 1
        self.clean = 0
        self.skipped += 1
        self.opt.zero_grad(set_to_none=True)
        if self.bad >= tc.max_bad_steps:
            raise FitError(f"loss or gradient was not finite at {self.bad} steps with "
                           f"fewer than {tc.rollback_every} good steps between them "
                           f"(last at step {step}, {self.rollbacks} rollback(s)): lower the "
                           "learning rates or check the inputs")
        if self.bad % tc.rollback_after == 0:
            restore(self.model, self.opt, self.good)
            self.rollbacks += 1
            self.log(f"[fit] warning: {self.bad} non-finite steps in a row at step {step}: "
                     "back to the last good state")

    def good_step(self, row: StepRecord) -> bool:
        """Step ``row.step`` was taken: keep a good state every ``rollback_every`` steps,
        and return to the best one if the fit diverges. True when it diverged once more
        than ``diverge_max_returns`` allows: the fit stops there."""
        tc = self.cfg.train
        step = row.step
        self.clean += 1
        if self.clean >= tc.rollback_every:
            # a rollback that is followed by a few good steps and then the same fault
            # must not reset the count: only a stretch of good steps does
            self.bad = 0
        watch = self.watch
        if watch is not None:
            watch.observe(row.pixel_flow)
        if tc.rollback_every and (step + 1) % tc.rollback_every == 0:
            self.good = copy_state(self.model, self.opt)
            if watch is not None and watch.improved():
                self.best = (step + 1, self.good)
        if watch is None or not watch.diverged():
            return False
        self.good = self.best[1]
        restore(self.model, self.opt, self.good)
        if self.returns >= tc.diverge_max_returns:
            self.log(f"[fit] warning: diverged again after {self.returns} returns: the fit "
                     f"stops at step {step + 1} with the state of step {self.best[0]}")
            return True
        self.returns += 1
        factor = scale_rates(self.opt, self.cfg, tc.diverge_lr_factor ** self.returns, step + 1)
        self.log(f"[fit] warning: the flow residual rose to {watch.mean():.1f} px at step "
                 f"{step + 1} from {watch.best:.1f} px: back to the state of step "
                 f"{self.best[0]}, learning rates x{factor:g}")
        watch.restart()
        return False

    def summary(self) -> str | None:
        """The line a fit ends with when it skipped steps (None when it skipped none)."""
        if not self.skipped:
            return None
        return (f"[fit] {self.skipped} step(s) skipped for a non-finite loss or gradient, "
                f"{self.rollbacks} rollback(s)")
