"""Saving and resuming a fit: model, optimiser, schedule, sampler state and step."""

from __future__ import annotations

import os
from pathlib import Path

import torch


def save_checkpoint(path: Path, step: int, fingerprint: str, model, optimiser, scheduler,
                    rng_state: dict, history: list[dict]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(dict(step=step, fingerprint=fingerprint, model=model.state_dict(),
                    optimiser=optimiser.state_dict(), scheduler=scheduler.state_dict(),
                    rng=rng_state, history=history), tmp)
    os.replace(tmp, path)  # a crash mid-write never leaves a broken checkpoint


def load_checkpoint(path: Path, fingerprint: str) -> dict | None:
    """The checkpoint at ``path`` if it exists and was made with the same settings."""
    if not path.exists():
        return None
    state = torch.load(path, map_location="cpu", weights_only=False)
    return state if state.get("fingerprint") == fingerprint else None
