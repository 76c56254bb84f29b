"""One compiled pass per coupling block, forward and backward (numba; see
``ompp.model.fast.kernels.block_forward``).

A block of the fast path is the first layer's grid rows and activation, one hidden layer,
the output layer, a sigmoid and the piecewise-linear map. Run as separate operations, each
writes an (N, width) array that the next reads back from memory. Here the points go through
the two small layers and the map in tiles of ``TILE`` whose activations stay in the
first-level cache, and each tile's activations are kept for the backward pass.

Inside a tile the activations are stored feature-major, (width, TILE): every loop of the
two layers then runs over the tile's points, contiguous, in full vector registers. (With
point-major rows of 28 or 56 features the two layers' forward took 6.1 ms for 16,384
points; feature-major, 3.2 ms.)
The grid rows and the piecewise map are the kernels of ``ompp.model.fast._numba_kernels``,
called once per tile on point-major rows. Weights are laid out as ``torch.nn.Linear``
keeps them: (out, in).
"""

from __future__ import annotations

import numpy as np

from ompp.model.fast._numba_kernels import (ONE, ZERO, _jit, grid_backward, grid_forward,
                                            pwl_backward, pwl_forward)

TILE = 64
"""Points per tile: 8 vectors of 8 float32 per feature; a tile's activations (56 + 28 + 10
features) take 24 KiB, within a 32 KiB first-level cache."""


@_jit
def _transpose(src, m, dst):
    """dst[c, p] = src[p, c] for the first m rows of src (rows, W) -> dst (W, TILE)."""
    for p in range(m):
        for c in range(src.shape[1]):
            dst[c, p] = src[p, c]


@_jit
def _untranspose(src, m, dst):
    """dst[p, c] = src[c, p] for the first m points of src (W, TILE) -> dst (rows, W)."""
    for p in range(m):
        for c in range(src.shape[0]):
            dst[p, c] = src[c, p]


@_jit
def _layers(a1t, w2, b2, w3, b3, slope, m, a2t, rt):
    """The hidden layer (leaky ReLU of negative slope ``slope``) and the output layer's
    sigmoid for the first m points of the tile a1t (H1, TILE): a2t (H2, TILE), rt (K, TILE)."""
    h2n, h1n = w2.shape
    for o in range(h2n):
        for p in range(m):
            a2t[o, p] = b2[o]
        for c in range(h1n):
            w = w2[o, c]
            for p in range(m):
                a2t[o, p] += w * a1t[c, p]
        for p in range(m):
            if a2t[o, p] < ZERO:
                a2t[o, p] *= slope
    for k in range(w3.shape[0]):
        for p in range(m):
            rt[k, p] = b3[k]
        for o in range(h2n):
            w = w3[k, o]
            for p in range(m):
                rt[k, p] += w * a2t[o, p]
        for p in range(m):
            rt[k, p] = ONE / (ONE + np.exp(-rt[k, p]))


@_jit
def _layers_backward(a1t, a2t, glt, w2, w3, slope, m, grad_w2, grad_b2, grad_w3, grad_b3,
                     g2t, g1t):
    """Back through the output and hidden layers for the first m points of the tile: glt
    (K, TILE) the gradient of the logits; adds the weights' gradients (each summed over the
    tile first, then added to the total: one running float32 sum over thousands of points
    that nearly cancel, as the output bias's, lost 10x the precision of torch's blocked
    sums) and writes g1t (H1, TILE), the gradient of the first layer's activation."""
    h2n, h1n = w2.shape
    nk = w3.shape[0]
    for k in range(nk):
        acc = ZERO
        for p in range(m):
            acc += glt[k, p]
        grad_b3[k] += acc
        for o in range(h2n):
            acc = ZERO
            for p in range(m):
                acc += glt[k, p] * a2t[o, p]
            grad_w3[k, o] += acc
    for o in range(h2n):
        for p in range(m):
            g2t[o, p] = ZERO
        for k in range(nk):
            w = w3[k, o]
            for p in range(m):
                g2t[o, p] += w * glt[k, p]
        for p in range(m):
            if a2t[o, p] <= ZERO:
                g2t[o, p] *= slope
        acc = ZERO
        for p in range(m):
            acc += g2t[o, p]
        grad_b2[o] += acc
        for c in range(h1n):
            acc = ZERO
            for p in range(m):
                acc += g2t[o, p] * a1t[c, p]
            grad_w2[o, c] += acc
    for c in range(h1n):
        for p in range(m):
            g1t[c, p] = ZERO
        for o in range(h2n):
            w = w2[o, c]
            for p in range(m):
                g1t[c, p] += w * g2t[o, p]


@_jit
def block_forward(table, u, v, extra, sides, offsets, lin_u, lin_v, slope, w2, b2, w3, b3,
                  z, n_control, min_increment, max_slope, inverse, a1, a2, r, y):
    """y (N,): the block's map (or its inverse) of z (N,), its knots from the MLP of the
    conditioning coordinates u, v (N,) and the frame rows ``extra`` (N,). Kept for the
    backward pass: a1 (N, H1) the first layer's activation, a2 (tiles, H2, TILE) the hidden
    layer's tile by tile, r (N, K) the sigmoid outputs."""
    n = z.shape[0]
    a1t = np.empty((w2.shape[1], TILE), np.float32)
    rt = np.empty((w3.shape[0], TILE), np.float32)
    for s in range(0, n, TILE):
        e = min(s + TILE, n)
        m = e - s
        grid_forward(table, u[s:e], v[s:e], extra[s:e], sides, offsets, lin_u, lin_v, slope,
                     a1[s:e])
        _transpose(a1[s:e], m, a1t)
        _layers(a1t, w2, b2, w3, b3, slope, m, a2[s // TILE], rt)
        _untranspose(rt, m, r[s:e])
        pwl_forward(z[s:e], r[s:e], n_control, min_increment, max_slope, inverse, y[s:e])


@_jit
def block_backward(table, u, v, extra, sides, offsets, lin_u, lin_v, slope, w2, w3,
                   z, g, n_control, min_increment, max_slope, inverse, a1, a2, r,
                   grad_table, grad_w2, grad_b2, grad_w3, grad_b3, grad_u, grad_v, grad_z):
    """Gradients of block_forward given g (N,), that of y, and what it kept (a1, a2, r):
    added into grad_table and the weights' gradients, written into grad_u, grad_v, grad_z
    (N,)."""
    n = z.shape[0]
    h2n, h1n = w2.shape
    nk = w3.shape[0]
    a1t = np.empty((h1n, TILE), np.float32)
    gl = np.empty((TILE, nk), np.float32)
    glt = np.empty((nk, TILE), np.float32)
    g2t = np.empty((h2n, TILE), np.float32)
    g1t = np.empty((h1n, TILE), np.float32)
    g1 = np.empty((TILE, h1n), np.float32)
    for s in range(0, n, TILE):
        e = min(s + TILE, n)
        m = e - s
        pwl_backward(z[s:e], r[s:e], g[s:e], n_control, min_increment, max_slope, inverse,
                     grad_z[s:e], gl[:m])
        _transpose(gl[:m], m, glt)
        _transpose(a1[s:e], m, a1t)
        _layers_backward(a1t, a2[s // TILE], glt, w2, w3, slope, m, grad_w2, grad_b2,
                         grad_w3, grad_b3, g2t, g1t)
        _untranspose(g1t, m, g1)
        grid_backward(table, u[s:e], v[s:e], extra[s:e], sides, offsets, lin_u, lin_v, slope,
                      a1[s:e], g1[:m], grad_table, grad_u[s:e], grad_v[s:e])
