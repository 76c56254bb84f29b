"""``EvalOptions``: how annotated videos are scored, beside which videos, with which
settings and where (``evaluate_video``, ``evaluate_variants``). Built once by
``ompp eval``, the notebooks and the benchmarks and handed down whole."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from ompp.common.errors import OmppInputError
from ompp.common.options import FIELDS as RUN_FIELDS
from ompp.common.options import RunOptions, with_old_keywords


@dataclass(frozen=True)
class EvalOptions:
    """How videos are scored.

    baseline: also score chained optical flow (``ompp.evaluation.baseline``) and compare
    the fit with it point by point. occlusion_variants: other occlusion tests
    (``inference.occlusion`` names) scored on the same fitted model, a row
    ``ompp/occ=NAME`` each. truth: a folder of annotated clips; the whole video is fitted
    and its first frames are scored against the same clip's annotations there.
    frames: fit only each video's first N frames and score the annotations among them
    (None: the whole video); the budget curve's lengths (``benchmarks/accuracy/budget_curve.py``).
    workers, threads: processes and torch threads per process of ``evaluate_variants``.
    record_dir: ``evaluate_variants`` writes ``record_dir/<video>/<variant>.rrd`` per fit.
    run: how each video is run (device, log, recorder, prepared-inputs folder)."""

    baseline: bool = True
    occlusion_variants: tuple[str, ...] = ()
    truth: str | Path | None = None
    frames: int | None = None
    workers: int = 1
    threads: int = 1
    record_dir: str | Path | None = None
    run: RunOptions = field(default_factory=RunOptions)

    def __post_init__(self):
        if self.frames is not None and (isinstance(self.frames, bool) or
                                        not isinstance(self.frames, int) or self.frames < 2):
            raise OmppInputError(f"frames: expected None or a whole number of at least 2 "
                                 f"frames, found {self.frames!r}")

    def but(self, **changes) -> "EvalOptions":
        """These options with some fields changed."""
        return dataclasses.replace(self, **changes)


FIELDS = tuple(f.name for f in dataclasses.fields(EvalOptions))


def legacy_eval_options(options: EvalOptions | None, given: dict, where: str,
                        accepted: tuple[str, ...]) -> EvalOptions:
    """``options`` with the keyword arguments ``given`` that earlier releases took one by
    one (``evaluate_video(..., log=..., baseline=...)``; those of ``RunOptions`` go to
    ``run``), with a DeprecationWarning naming the new way (``with_old_keywords``)."""
    def apply(opts: EvalOptions, kw: dict) -> EvalOptions:
        run = {k: v for k, v in kw.items() if k in RUN_FIELDS and k not in FIELDS}
        own = {k: v for k, v in kw.items() if k not in run}
        if "occlusion_variants" in own:
            own["occlusion_variants"] = tuple(own["occlusion_variants"])
        return opts.but(run=opts.run.but(**run), **own)

    return with_old_keywords(options, given, where, EvalOptions, accepted, apply)
