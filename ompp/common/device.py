"""Choosing the compute device at run time (never a hard-coded default)."""

from __future__ import annotations

import torch

from ompp.common.errors import OmppInputError


def resolve_device(name: str | None = "auto") -> torch.device:
    """``auto`` picks a CUDA GPU when one is usable, else the CPU; ``cpu``/``cuda[:k]`` as named."""
    if name in (None, "auto"):
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(name)
    except (RuntimeError, TypeError):
        raise OmppInputError(f"device {name!r}: expected auto, cpu or cuda[:k]") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise OmppInputError(f"device {name!r} was asked for but no CUDA GPU is usable here")
    return dev
