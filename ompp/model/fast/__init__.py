"""The fast training step: fused grid and piecewise-linear operations with hand-written
backward passes (``fused_ops``), compiled CPU loops (``kernels`` over ``_numba_kernels``),
and depth-map sampling (``sampling_ops``)."""
