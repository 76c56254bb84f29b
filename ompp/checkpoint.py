"""Saving and resuming a fit: model, optimiser, schedule, sampler state and step.

The work folder keeps the newest checkpoint and the one before it. A checkpoint that does
not load (zero bytes, cut off, overwritten) is moved aside with a one-line warning and the
previous one is tried, so a damaged file never blocks a work folder.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Callable

import torch


def previous_path(path: Path) -> Path:
    """Where the checkpoint before the newest is kept."""
    return path.with_name(path.stem + ".prev" + path.suffix)


def save_checkpoint(path: Path, step: int, fingerprint: str, model, optimiser, scheduler,
                    rng_state: dict, history: list[dict]) -> None:
    """Write the state after ``step`` completed steps. The file is written beside and
    renamed over the old one, which becomes ``previous_path``: a crash mid-write never
    leaves only a broken checkpoint."""
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        torch.save(dict(step=step, fingerprint=fingerprint, model=model.state_dict(),
                        optimiser=optimiser.state_dict(), scheduler=scheduler.state_dict(),
                        rng=rng_state, history=history), tmp)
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


def load_checkpoint(path: Path, fingerprint: str,
                    log: Callable[[str], None] = print) -> dict | None:
    """The newest loadable checkpoint at ``path`` (else its previous one) that was made with
    the same settings; None when there is none. Broken files are moved aside."""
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
        return None  # made with other settings: a fresh fit replaces it
    return None
