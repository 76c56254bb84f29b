"""Saving and resuming a fit: model, optimiser, schedule, sampler state and step.

The work folder keeps the newest checkpoint and the one before it. A checkpoint that does
not load (zero bytes, cut off, overwritten) is moved aside with a one-line warning and the
previous one is tried, so a damaged file never blocks a work folder. A fit made with other
settings (or on another video) is not thrown away: it moves to ``kept/<key>`` with a
one-line note, and the same settings again resume it.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import time
from pathlib import Path
from typing import Callable

import torch

from ompp.common.errors import failed_write


def previous_path(path: Path) -> Path:
    """Where the checkpoint before the newest is kept."""
    return path.with_name(path.stem + ".prev" + path.suffix)


def save_checkpoint(path: Path, step: int, fingerprint: str, learner, rng_state: dict,
                    history: list[dict]) -> None:
    """Write the state after ``step`` completed steps of ``learner`` (an
    ``ompp.fit.optimiser.Learner``: model, optimiser, schedule). The file is written beside and
    renamed over the old one, which becomes ``previous_path``: a crash mid-write never
    leaves only a broken checkpoint."""
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    model, optimiser, scheduler = learner
    try:
        try:
            torch.save(dict(step=step, fingerprint=fingerprint, model=model.state_dict(),
                            optimiser=optimiser.state_dict(), scheduler=scheduler.state_dict(),
                            rng=rng_state, history=history), tmp)
        except RuntimeError as e:
            raise failed_write(e, path) from e
        if path.exists():
            os.replace(path, previous_path(path))
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _aside(path: Path, log: Callable[[str], None], why: str) -> None:
    broken = path.with_name(f"{path.name}.broken-{time.strftime('%Y%m%d-%H%M%S')}")
    os.replace(path, broken)
    log(f"[fit] warning: checkpoint {str(path)!r} does not load ({why}); moved to "
        f"{broken.name}")


KEPT = "kept"
"""Sub-folder of the fit folder where fits made with other settings are kept."""
KEEP_FITS = 3
"""Fits kept besides the current one; the oldest beyond this are deleted."""


def fit_key(fingerprint: str) -> str:
    """The short name of a fit's fingerprint: its folder under ``KEPT``."""
    return hashlib.sha1(fingerprint.encode()).hexdigest()[:12]


def _why_other(theirs: str, mine: str) -> str:
    same_settings = theirs.split(":")[0] == mine.split(":")[0]
    return ("made on other inputs (another video, or other preparation settings)"
            if same_settings else "made with other settings")


def _park(path: Path, theirs: str, mine: str, log: Callable[[str], None]) -> None:
    """Move the checkpoint at ``path`` (and its previous one), made with fingerprint
    ``theirs``, to ``KEPT/fit_key(theirs)``, so that going back to those settings resumes
    it instead of fitting again."""
    dest = path.parent / KEPT / fit_key(theirs)
    dest.mkdir(parents=True, exist_ok=True)
    for p in (path, previous_path(path)):
        if p.exists():
            os.replace(p, dest / p.name)
    log(f"[fit] the fit in {path.parent} was {_why_other(theirs, mine)}: kept in "
        f"{KEPT}/{dest.name} (the same settings again resume it); fitting anew")
    kept = sorted((d for d in (path.parent / KEPT).iterdir() if d.is_dir()),
                  key=lambda d: d.stat().st_mtime)
    for old in kept[:-KEEP_FITS]:
        shutil.rmtree(old, ignore_errors=True)
        log(f"[fit] deleted the oldest kept fit {KEPT}/{old.name} (at most {KEEP_FITS} kept)")


def _unpark(path: Path, mine: str, log: Callable[[str], None]) -> bool:
    """Bring a kept fit made with fingerprint ``mine`` back to ``path``; whether one was."""
    src = path.parent / KEPT / fit_key(mine)
    if not (src / path.name).exists() and not (src / previous_path(path).name).exists():
        return False
    for name in (path.name, previous_path(path).name):
        if (src / name).exists():
            os.replace(src / name, path.parent / name)
    shutil.rmtree(src, ignore_errors=True)
    log(f"[fit] a fit made with these settings was kept in {KEPT}/{src.name}: resuming it")
    return True


def load_checkpoint(path: Path, fingerprint: str,
                    log: Callable[[str], None] = print) -> dict | None:
    """The newest loadable checkpoint at ``path`` (else its previous one) that was made with
    the same settings; None when there is none. Broken files are moved aside; a fit made
    with other settings is kept (``KEPT``) and one kept with these settings is resumed."""
    for p in (path, previous_path(path)):
        if not p.exists():
            continue
        try:
            state = torch.load(p, map_location="cpu", weights_only=False)
            if not isinstance(state, dict) or "step" not in state:
                raise ValueError("not a checkpoint")
        except Exception as e:  # any damage: EOF, unpickling, zip and type errors
            _aside(p, log, f"{type(e).__name__}: {str(e)[:80]}")
            continue
        if state.get("fingerprint") == fingerprint:
            if p != path:
                log(f"[fit] resuming from the previous checkpoint {p.name}")
            return state
        _park(path, str(state.get("fingerprint")), fingerprint, log)
        break
    if _unpark(path, fingerprint, log):
        return load_checkpoint(path, fingerprint, log)
    return None


class Checkpointer:
    """Where and when one fit saves: ``path`` (None: never), every ``every`` steps or
    ``seconds`` seconds (0: not by that rule), under ``fingerprint``. A checkpoint that
    cannot be written (a full disk) is a warning: the fit goes on."""

    def __init__(self, path: Path | None, fingerprint: str, every: int, seconds: float,
                 log: Callable[[str], None]):
        self.path, self.fingerprint, self.every, self.seconds = path, fingerprint, every, seconds
        self.log = log
        self.last = time.monotonic()
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)

    def due(self, steps_done: int) -> bool:
        """Whether the fit should save after ``steps_done`` steps."""
        return bool((self.every and steps_done % self.every == 0)
                    or (self.seconds and time.monotonic() - self.last >= self.seconds))

    def save(self, steps_done: int, learner, sampler, history) -> bool:
        """Save the state after ``steps_done`` steps of ``learner`` (model, optimiser,
        schedule) and ``sampler``; whether a checkpoint was written."""
        if self.path is None:
            return False
        try:
            save_checkpoint(self.path, steps_done, self.fingerprint, learner,
                            sampler.generator_state(), [r.as_row() for r in history])
            return True
        except OSError as e:
            self.log(f"[fit] warning: checkpoint at step {steps_done} not written "
                     f"({e.strerror or e}); fitting goes on")
            return False
        finally:
            # a failed save waits for the next turn too, not one warning per step
            self.last = time.monotonic()
