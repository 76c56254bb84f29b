"""Which code computes the model's predictions: one object, chosen once per fit from the
config and the device, carried by the model to every operation that has more than one
implementation, and named in the run's log and recording.

Three backends compute the same function with the same parameters (equal up to float32
rounding, ``tests/test_fused_ops.py``):

- ``reference``: the direct transcription (``DeformConfig.impl="reference"``, or the
  affine block, which has one implementation): autograd through every small operation;
- ``fast/torch``: the fused first layer and the hand-written backward passes
  (``ompp.model.fast.fused_ops``) as torch operations: what a GPU runs;
- ``fast/numba``: the same with their loops compiled by numba (``ompp.model.fast.kernels``,
  float32 on a CPU), and ``fast/numba-block`` with each coupling block in one compiled
  pass (``DeformConfig.block_kernel``, measured slower on the development machine).

Nothing below the choice reads the environment: ``OMPP_NUMBA`` and ``OMPP_BLOCK_KERNEL`` are
read once at the start of a run (``ompp.run.environment``) into the config's fields
``deform.kernels`` and ``deform.block_kernel``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ompp.common.errors import OmppInputError
from ompp.config import DeformConfig
from ompp.model.fast import kernels


@dataclass(frozen=True)
class Backend:
    """How the model computes; frozen, so one choice holds for the whole fit."""

    fused: bool
    """The fast path: fused first layer, hand-written backward passes, and the loss's depth
    lookups in one call per batch (``TrackerModel.predict``). False: the reference."""
    compiled: bool = False
    """The fast path's operations and depth lookups run as numba kernels wherever their
    tensors are float32 on a CPU (``ompp.model.fast.kernels.serves``). False: torch
    operations."""
    block_kernel: bool = False
    """Each coupling block of two hidden layers as one compiled pass (with ``compiled``)."""
    fused_optimiser: bool = True
    """Adam runs its fused update (one kernel per parameter instead of a dozen elementwise
    operations); the reference keeps the default loop it was measured with."""

    def __post_init__(self):
        if self.compiled and not self.fused:
            raise ValueError("Backend: compiled kernels serve the fast path only")
        if self.block_kernel and not self.compiled:
            raise ValueError("Backend: the block kernel needs the compiled kernels")

    @property
    def name(self) -> str:
        """``reference``, ``fast/torch``, ``fast/numba`` or ``fast/numba-block``."""
        if not self.fused:
            return "reference"
        if not self.compiled:
            return "fast/torch"
        return "fast/numba-block" if self.block_kernel else "fast/numba"

    def serves(self, t: Tensor) -> bool:
        """Whether the compiled kernels compute an operation on tensors like ``t``."""
        return self.compiled and kernels.serves(t)


REFERENCE = Backend(fused=False, fused_optimiser=False)
TORCH = Backend(fused=True)
"""The two backends that need nothing installed and run on any device."""


def choose_backend(cfg: DeformConfig, device: torch.device | str = "cpu") -> Backend:
    """The backend of a model with ``cfg`` on ``device``: the fast path unless ``cfg.impl``
    is ``reference`` or the block is the affine one; numba kernels where ``cfg.kernels``
    allows them (``auto``: on a CPU where numba is installed; ``numba``: required, an error
    elsewhere; ``torch``: never)."""
    device = torch.device(device)
    if cfg.impl == "reference":
        return REFERENCE
    if cfg.block != "cadex++":   # the affine block has one implementation
        return Backend(fused=False)
    if cfg.kernels == "torch":
        return TORCH
    usable = device.type == "cpu" and kernels.installed()
    if cfg.kernels == "numba" and not usable:
        found = (f"a {device.type} device" if device.type != "cpu"
                 else "no numba installed (pip install numba)")
        raise OmppInputError(f"config field 'deform.kernels': expected 'numba' kernels on a "
                             f"CPU with numba installed, found {found}")
    if not usable:
        return TORCH
    return Backend(fused=True, compiled=True, block_kernel=cfg.block_kernel)
