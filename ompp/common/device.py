"""Choosing the compute device at run time (never a hard-coded default), and the small
constants a step uses, made once on it."""

from __future__ import annotations

import functools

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


@functools.lru_cache(maxsize=256)
def _constant(values: tuple, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    return torch.tensor(values, dtype=dtype, device=device)


def constant(values, like: torch.Tensor, dtype: torch.dtype | None = None) -> torch.Tensor:
    """The tensor of ``values`` (numbers, or a tuple of tuples) on ``like``'s device, of its
    dtype (or ``dtype``), made once per (values, dtype, device) and kept: a step's small
    constants are not copied from the host on every call. Read-only: never change it in
    place."""
    values = tuple(tuple(v) if isinstance(v, (list, tuple)) else v for v in values)
    return _constant(values, dtype or like.dtype, like.device)
