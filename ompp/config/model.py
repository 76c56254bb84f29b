"""The deformation's settings: its feature grids (``GridConfig``) and its coupling blocks
(``DeformConfig``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from data_prep.ranges import (above, at_least,
                              check_fields)
from ompp.common.errors import OmppInputError


@dataclass(frozen=True)
class GridConfig:
    """Multi-resolution temporal (1-D) and spatial (2-D) latent feature grids."""

    SECTION = "grids"
    RANGES = dict(
        temporal_divisor=at_least(1, 10_000), temporal_multipliers=at_least(1, 10_000),
        temporal_channels=at_least(1, 4096), spatial_resolutions=at_least(1, 10_000),
        spatial_channels=at_least(1, 4096), min_resolution=at_least(1, 10_000),
        temporal_init_std=at_least(0.0, 10.0), spatial_init_std=at_least(0.0, 10.0))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)

    temporal_divisor: int = 20
    """Temporal base resolution is ``T // temporal_divisor`` (at least 1)."""
    temporal_multipliers: tuple[int, ...] = (1, 5, 13)
    """Temporal resolutions are the base times these (release: T//20, 5*(T//20), 13*(T//20))."""
    temporal_per_frame: bool = False
    """Add a finest temporal grid with one node per frame (resolution T). The release's
    finest grid has 13 * (T // 20) nodes: 0.65 per frame on long videos, 0.41 on a 32-frame
    clip (the floor), so the code of a frame between two nodes is their mix and motion that
    changes within two or three frames is out of reach. Off: it helped a 600-step fit,
    not a full one (benchmarks/results/config_choices.md)."""
    temporal_channels: int = 16
    """Channels of each temporal grid."""
    spatial_resolutions: tuple[int, ...] = (12, 96)
    """Side of each 2-D spatial grid (one set per coupling block)."""
    spatial_channels: int = 32
    """Channels of each spatial grid."""
    min_resolution: int = 2
    """No grid is coarser than this (the release breaks for T < 20)."""
    temporal_init_std: float = 1e-3
    """Temporal grids start as ``randn * temporal_init_std``."""
    spatial_init_std: float = 1e-4
    """Spatial grids start as ``randn * spatial_init_std``."""


@dataclass(frozen=True)
class DeformConfig:
    """The invertible deformation network between each frame and the canonical space."""

    SECTION = "deform"
    RANGES = dict(
        n_blocks=at_least(1, 64), hidden=at_least(1, 4096), n_control=at_least(2, 256),
        min_increment=above(0.0, 1.0), max_slope=above(1.0, 100.0),
        leaky_slope=at_least(0.0, 1.0), init_output_scale=at_least(0.0, 10.0),
        affine_hidden=at_least(1, 4096), affine_max_log_scale=above(0.0, 20.0))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)
        if self.n_control % 2:
            raise OmppInputError(f"config field 'deform.n_control': expected an even "
                                 f"number (half left, half right of 0), found {self.n_control}")

    block: Literal["cadex++", "affine"] = "cadex++"
    """``cadex++``: piecewise-linear coupling with local latent grids (the paper);
    ``affine``: OmniMotion-style ``z' = k z + b`` from a global MLP (the "No CaDeX++" ablation)."""
    n_blocks: int = 6
    """Number of coupling blocks; masks come from two concatenated permutations of (x, y, z)."""
    hidden: tuple[int, ...] = (56, 28)
    """Hidden widths of each block's tiny MLP (release 112 -> 56 -> 28 -> 10)."""
    n_control: int = 4
    """Inner control points B of the piecewise-linear map (half left, half right of 0)."""
    min_increment: float = 1e-3
    """Added to every knot increment so that no piece degenerates and the inverse stays exact."""
    max_slope: float = 2.0
    """Outer slopes are ``max_slope * sigmoid(.)`` (release: 2*k, in (0, 2))."""
    leaky_slope: float = 0.01
    """Negative slope of the LeakyReLU between MLP layers."""
    init_output_scale: float = 1e-2
    """The last MLP layer starts with weights scaled by this and zero bias, so that a fresh
    block is close to the identity (sigmoid(0) = 0.5 gives knots at +-0.5, +-1, slopes 1)."""
    affine_hidden: tuple[int, ...] = (128, 128)
    """Hidden widths of the global MLP of the affine block."""
    affine_max_log_scale: float = 2.0
    """The affine block's scale is ``exp(affine_max_log_scale * tanh(.))``."""
    impl: Literal["fast", "reference"] = "fast"
    """How the CaDeX++ stack is computed (the same function and parameters either way; see
    ``ompp/model/bijections.py``): ``fast`` (fused first layer, hand-written backward passes) or
    ``reference`` (the direct transcription, kept to measure against). The affine block has
    one implementation."""
    kernels: Literal["auto", "numba", "torch"] = "auto"
    """What computes the fast path's operations (``ompp.model.backend.choose_backend``):
    ``auto``, numba's compiled kernels on a CPU where numba is installed and torch
    operations elsewhere; ``numba``, the kernels or an error; ``torch``, torch operations
    (``OMPP_NUMBA=0`` at the start of a run sets it). The same values up to float32
    rounding, so a fit resumes across it."""
    block_kernel: bool = False
    """Each coupling block as one compiled pass forward and one backward (with the numba
    kernels; ``OMPP_BLOCK_KERNEL=1`` at the start of a run sets it). Off: on the 2-core AVX2
    development machine its loops ran the block's two small layers at 25 GFLOP/s against
    MKL's 37, which cost more than the passes over memory it saves (the step x0.82-0.86 of
    the per-operation path at 16k and 98k; ``benchmarks/speed/fit_speed.py --parts block``)."""


BACKEND_FIELDS = ("kernels", "block_kernel")
"""DeformConfig fields that choose the code that computes the model, not what it computes
(the same values up to float32 rounding): left out of the fit's fingerprint, so changing
them keeps its checkpoints."""
