"""Compiled CPU kernels of the fast deformation path (numba), one loop over points each.

On a CPU, the fast path's two custom operations (``ompp.model.fast.fused_ops``) spend their time in
dozens of small tensor operations (knots, comparisons, gathers, cumulated sums) and in the
scatter of the grid lookups' backward pass, which torch's ``index_add_`` does at about a
float per nanosecond. Written as plain loops and compiled by numba, each becomes one pass
over the points: the piecewise-linear map and its gradient cost about 50x less, the
grid scatter 6-8x less. Numba is optional: without it (or with ``deform.kernels="torch"``),
and on a GPU, ``ompp.model.fast.fused_ops`` computes the same values with torch operations.
Whether they run is the backend's choice (``ompp.model.backend``), made once per fit; this
module reads no environment.

Threads: the kernels release the GIL; with ``torch.get_num_threads() > 1`` the points are
split into one chunk per thread, run side by side from a thread pool, and the gradient
tables of the chunks are summed.

Values agree with the torch operations up to float32 rounding (sums are reassociated).
"""

from __future__ import annotations

import functools
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch
from torch import Tensor

MIN_CHUNK = 4096
"""Fewer points than this per thread run in one chunk (threads would cost more than they
save)."""


@functools.lru_cache(maxsize=1)
def _compiled():
    """The compiled kernels (``ompp.model.fast._numba_kernels``), or None where numba is
    missing. numba compiles them on first use and caches them on disk, so only a first run
    pays a few seconds."""
    try:
        from ompp.model.fast import _numba_kernels
    except ImportError:
        return None
    return _numba_kernels


def installed() -> bool:
    """Whether numba is installed, so that the kernels can run."""
    return _compiled() is not None


def serves(t: Tensor) -> bool:
    """Whether the kernels can compute on tensors like ``t``: float32 on the CPU, numba
    installed. The backend asks it (``Backend.serves``); a tensor moved to a GPU after the
    choice falls back to torch operations rather than failing."""
    return t.device.type == "cpu" and t.dtype == torch.float32 and installed()


@functools.lru_cache(maxsize=4)
def _pool(workers: int) -> ThreadPoolExecutor:
    return ThreadPoolExecutor(workers, thread_name_prefix="ompp-kernel")


def _chunks(n: int) -> list[slice]:
    k = max(1, min(torch.get_num_threads(), n // MIN_CHUNK))
    bounds = np.linspace(0, n, k + 1).round().astype(int)
    return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


def _run(fn, chunks: list[slice], per_chunk) -> None:
    """fn(*per_chunk(s)) for every chunk, side by side when there are several."""
    if len(chunks) == 1:
        fn(*per_chunk(chunks[0]))
        return
    list(_pool(len(chunks)).map(lambda s: fn(*per_chunk(s)), chunks))


def _run_summed(fn, chunks: list[slice], shapes: list[tuple], per_chunk) -> list[np.ndarray]:
    """A backward kernel that adds into gradients of ``shapes``: ``fn(*per_chunk(s, grads))``
    for every chunk s, each chunk into zeroed gradients of its own (threads never write to
    one array), summed over the chunks. Returns the float32 sums, one per shape."""
    grads = [np.zeros((len(chunks),) + tuple(shape), np.float32) for shape in shapes]
    index = {s.start: c for c, s in enumerate(chunks)}
    _run(fn, chunks, lambda s: per_chunk(s, [g[index[s.start]] for g in grads]))
    return [g[0] if len(chunks) == 1 else g.sum(0) for g in grads]


def _run_scattering(fn, n: int, shape: tuple, per_chunk) -> np.ndarray:
    """``_run_summed`` over ``_chunks(n)`` into one gradient of ``shape``:
    ``fn(*per_chunk(s, grad))``. Returns the (shape) float32 sum."""
    return _run_summed(fn, _chunks(n), [shape], lambda s, g: per_chunk(s, g[0]))[0]


def _np(t: Tensor) -> np.ndarray:
    return t.detach().contiguous().numpy()


def _position(t: Tensor) -> np.ndarray:
    """A coordinate array for the loops, NaN read as 0. The loops turn a coordinate into a
    node index with ``int(floor(.))``, which is undefined for NaN (an index anywhere: it
    corrupted memory, seen here). A NaN position comes from a fit that has already failed
    (its loss is NaN through the mapped coordinate, and its step is not taken), so reading
    it at a valid node is enough; finite coordinates are passed unchanged (the same bits)."""
    a = _np(t)
    # a read of the array, no copy, in the usual case of no NaN
    return np.nan_to_num(a, nan=0.0, posinf=np.inf, neginf=-np.inf) if np.isnan(a).any() else a


def pwl_forward(z: Tensor, logits: Tensor, n_control: int, min_increment: float,
                max_slope: float, inverse: bool) -> Tensor:
    """See ``ompp.model.fast.fused_ops.piecewise_linear_fused``: z (N,), logits (N, 2B+2) ->
    (N,)."""
    k = _compiled().pwl_forward
    zn, rn = _np(z), _np(torch.sigmoid(logits))
    y = np.empty_like(zn)
    _run(k, _chunks(len(zn)), lambda s: (zn[s], rn[s], n_control, np.float32(min_increment),
                                         np.float32(max_slope), inverse, y[s]))
    return torch.from_numpy(y)


def pwl_backward(z: Tensor, logits: Tensor, g: Tensor, n_control: int, min_increment: float,
                 max_slope: float, inverse: bool) -> tuple[Tensor, Tensor]:
    """Gradients (N,), (N, 2B+2) of ``pwl_forward`` with respect to z and logits."""
    k = _compiled().pwl_backward
    r = torch.sigmoid(logits)
    zn, rn, gn = _np(z), _np(r), _np(g)
    gz, gl = np.empty_like(zn), np.empty_like(rn)
    _run(k, _chunks(len(zn)), lambda s: (zn[s], rn[s], gn[s], n_control,
                                         np.float32(min_increment), np.float32(max_slope),
                                         inverse, gz[s], gl[s]))
    return torch.from_numpy(gz), torch.from_numpy(gl)


def _levels(levels) -> tuple[np.ndarray, np.ndarray]:
    return (np.array([s for s, _ in levels], np.int64),
            np.array([o for _, o in levels], np.int64))


def grid_forward(table: Tensor, u: Tensor, v: Tensor, extra: Tensor, levels,
                 linear: tuple[int, int] | None, slope: float | None) -> Tensor:
    """See ``ompp.model.fast.fused_ops.grid_rows``."""
    k = _compiled().grid_forward
    tn, un, vn, en = _np(table), _position(u), _position(v), _np(extra)
    sides, offsets = _levels(levels)
    lu, lv = linear if linear is not None else (-1, -1)
    out = np.empty((len(un), tn.shape[1]), np.float32)
    sl = np.float32(-1.0 if slope is None else slope)
    _run(k, _chunks(len(un)), lambda s: (tn, un[s], vn[s], en[s], sides, offsets, lu, lv, sl,
                                         out[s]))
    return torch.from_numpy(out)


def grid_backward(table: Tensor, u: Tensor, v: Tensor, extra: Tensor, levels,
                  linear: tuple[int, int] | None, slope: float | None, out: Tensor, g: Tensor
                  ) -> tuple[Tensor, Tensor, Tensor]:
    """Gradients of ``grid_forward`` (whose output was ``out``) with respect to table
    (R, D), u (N,) and v (N,)."""
    k = _compiled().grid_backward
    tn, un, vn, en, gn, on = (_np(table), _position(u), _position(v), _np(extra), _np(g),
                              _np(out))
    sl = np.float32(-1.0 if slope is None else slope)
    sides, offsets = _levels(levels)
    lu, lv = linear if linear is not None else (-1, -1)
    gu, gv = np.empty_like(un), np.empty_like(vn)
    grad = _run_scattering(k, len(un), tn.shape, lambda s, grad: (
        tn, un[s], vn[s], en[s], sides, offsets, lu, lv, sl, on[s], gn[s], grad, gu[s], gv[s]))
    return torch.from_numpy(grad), torch.from_numpy(gu), torch.from_numpy(gv)


def map_forward(maps: Tensor, t: Tensor, px: Tensor, py: Tensor) -> Tensor:
    """See ``ompp.model.fast.sampling_ops.sample_maps``: maps (T, h, w), t (N,) long, px, py (N,)
    map
    pixel coordinates clamped to the map -> (N,)."""
    k = _compiled().map_forward
    mn, tn, xn, yn = _np(maps), _np(t), _position(px), _position(py)
    out = np.empty_like(xn)
    _run(k, _chunks(len(tn)), lambda s: (mn, tn[s], xn[s], yn[s], out[s]))
    return torch.from_numpy(out)


def map_backward(maps: Tensor, t: Tensor, px: Tensor, py: Tensor, g: Tensor
                 ) -> tuple[Tensor, Tensor, Tensor]:
    """Gradients of ``map_forward`` with respect to maps (T, h, w), px and py (N,)."""
    k = _compiled().map_backward
    mn, tn, xn, yn, gn = _np(maps), _np(t), _position(px), _position(py), _np(g)
    gx, gy = np.empty_like(xn), np.empty_like(yn)
    grad = _run_scattering(k, len(tn), mn.shape, lambda s, grad: (
        mn, tn[s], xn[s], yn[s], gn[s], grad, gx[s], gy[s]))
    return torch.from_numpy(grad), torch.from_numpy(gx), torch.from_numpy(gy)


@functools.lru_cache(maxsize=1)
def _block():
    from ompp.model.fast import _numba_block
    return _numba_block


def _block_args(table, u, v, extra, levels, linear, slope):
    sides, offsets = _levels(levels)
    lu, lv = linear
    return (_np(table), _position(u), _position(v), _np(extra), sides, offsets, lu, lv,
            np.float32(slope))


def _tile_chunks(n: int, tile: int) -> list[slice]:
    """``_chunks`` with every boundary on a whole tile, so that a chunk's tiles are the
    whole call's; chunks left empty by the rounding dropped."""
    bounds = [slice(min(n, tile * -(-c.start // tile)), min(n, tile * -(-c.stop // tile)))
              for c in _chunks(n)]
    return [c for c in bounds if c.stop > c.start]


def block_forward(table, u, v, extra, levels, linear, slope, w2, b2, w3, b3, z, n_control,
                  min_increment, max_slope, inverse) -> tuple[Tensor, tuple[Tensor, ...]]:
    """See ``ompp.model.fast.fused_ops.coupling_block``: y (N,) and what ``block_backward``
    reads instead of computing it again (the three layers' activations)."""
    kb = _block()
    tn, un, vn, en, *rest = _block_args(table, u, v, extra, levels, linear, slope)
    weights = tuple(_np(w) for w in (w2, b2, w3, b3))
    zn = _np(z)
    n = len(zn)
    y = np.empty_like(zn)
    a1 = np.empty((n, tn.shape[1]), np.float32)
    a2 = np.empty((-(-n // kb.TILE), w2.shape[0], kb.TILE), np.float32)
    r = np.empty((n, w3.shape[0]), np.float32)
    pwl = (n_control, np.float32(min_increment), np.float32(max_slope), inverse)

    def args(s):
        tiles = slice(s.start // kb.TILE, -(-s.stop // kb.TILE))
        return (tn, un[s], vn[s], en[s], *rest, *weights, zn[s], *pwl, a1[s], a2[tiles], r[s],
                y[s])
    _run(kb.block_forward, _tile_chunks(n, kb.TILE), args)
    return torch.from_numpy(y), tuple(torch.from_numpy(x) for x in (a1, a2, r))


def block_backward(table, u, v, extra, levels, linear, slope, w2, w3, z, g, n_control,
                   min_increment, max_slope, inverse, kept) -> tuple[Tensor, ...]:
    """Gradients of ``block_forward`` (``kept``: its activations, so the biases are not
    needed) with respect to table, u, v, z, w2, b2, w3, b3."""
    kb = _block()
    tn, un, vn, en, *rest = _block_args(table, u, v, extra, levels, linear, slope)
    w2n, w3n = _np(w2), _np(w3)
    a1, a2, r = (_np(x) for x in kept)
    zn, gn = _np(z), _np(g)
    gu, gv, gz = np.empty_like(un), np.empty_like(vn), np.empty_like(zn)
    pwl = (n_control, np.float32(min_increment), np.float32(max_slope), inverse)
    shapes = [tn.shape, w2n.shape, w2n.shape[:1], w3n.shape, w3n.shape[:1]]

    def args(s, grads):
        tiles = slice(s.start // kb.TILE, -(-s.stop // kb.TILE))
        return (tn, un[s], vn[s], en[s], *rest, w2n, w3n, zn[s], gn[s], *pwl, a1[s],
                a2[tiles], r[s], *grads, gu[s], gv[s], gz[s])
    sums = _run_summed(kb.block_backward, _tile_chunks(len(zn), kb.TILE), shapes, args)
    g_table, g_w2, g_b2, g_w3, g_b3 = (torch.from_numpy(x) for x in sums)
    return (g_table, torch.from_numpy(gu), torch.from_numpy(gv), torch.from_numpy(gz),
            g_w2, g_b2, g_w3, g_b3)
