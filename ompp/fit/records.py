"""What one fitting step reports: the loss terms, learning rates, gradient norms and the
batch's correspondence counts, for the progress line, the recording, the plots and the
checkpoint's history."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class StepRecord:
    """One step of a fit. ``losses`` has every loss term by name and ``"total"``; ``lrs``
    the learning rate of each optimiser group (``deform``, ``depth``); ``grad_norms`` the
    gradient norm of each group before clipping."""

    step: int
    losses: dict[str, float]
    lrs: dict[str, float] = field(default_factory=dict)
    grad_norms: dict[str, float] = field(default_factory=dict)
    n_flow: int = 0
    n_longterm: int = 0

    @property
    def total(self) -> float:
        return self.losses["total"]

    @property
    def pixel_flow(self) -> float:
        """The mean pixel error of the step's flow correspondences: the residual a fit's
        progress line and divergence watch follow."""
        return self.losses["pixel_flow"]

    def as_row(self) -> dict[str, float]:
        """A flat dict (``lr/<group>``, ``grad/<group>``), the layout stored in checkpoints."""
        return dict(self.losses, step=self.step, n_flow=self.n_flow, n_longterm=self.n_longterm,
                    **{f"lr/{k}": v for k, v in self.lrs.items()},
                    **{f"grad/{k}": v for k, v in self.grad_norms.items()})

    @classmethod
    def from_row(cls, row: dict) -> "StepRecord":
        """The inverse of ``as_row``."""
        losses, lrs, grads = {}, {}, {}
        for k, v in row.items():
            if k in ("step", "n_flow", "n_longterm"):
                continue
            if k.startswith("lr/"):
                lrs[k[3:]] = float(v)
            elif k.startswith("grad/"):
                grads[k[5:]] = float(v)
            else:
                losses[k] = float(v)
        return cls(int(row["step"]), losses, lrs, grads, int(row.get("n_flow", 0)),
                   int(row.get("n_longterm", 0)))
