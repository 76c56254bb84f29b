"""What a fused coupling-block kernel's arithmetic would run at: the block's MLP as compiled
loops over points (plain, tiled, in blocks of 4 points) against batched torch products, in
FLOP/s (``python benchmarks/speed/fit_speed.py --parts loop-mlp``, and part of
``roofline.py``'s table)."""

from __future__ import annotations


import torch

from benchmarks.speed.timing import best_rate

TILE_POINTS = 16
"""Points per tile of ``loop_mlp``'s tiled variant (the points innermost, for SIMD)."""


def loop_mlp(n: int = 32768, h1: int = 56, h2: int = 28, out: int = 10) -> dict:
    """What a fused coupling-block kernel's arithmetic would run at: the block's MLP
    (h1 -> h2 -> out, leaky ReLU between) forward and its backward (input and weight
    gradients) written as one loop over points and compiled by numba, against the same
    arithmetic as batched torch products over the n points, in FLOP/s."""
    import numba
    import numpy as np

    @numba.njit(cache=False, fastmath=True, nogil=True)
    def mlp_loop(a1, w2, b2, w3, b3, g, gw2, gw3, ga1):
        m, k1 = a1.shape
        k2 = w2.shape[0]
        k3 = w3.shape[0]
        h = np.empty(k2, np.float32)
        o = np.empty(k3, np.float32)
        dh = np.empty(k2, np.float32)
        for i in range(m):
            for j in range(k2):
                acc = b2[j]
                for c in range(k1):
                    acc += w2[j, c] * a1[i, c]
                h[j] = acc if acc > 0 else np.float32(0.01) * acc
            for j in range(k3):
                acc = b3[j]
                for c in range(k2):
                    acc += w3[j, c] * h[c]
                o[j] = acc
            # backward, with g standing for the logits' gradient
            for c in range(k2):
                dh[c] = 0
            for j in range(k3):
                gj = g[i, j]
                for c in range(k2):
                    gw3[j, c] += gj * h[c]
                    dh[c] += gj * w3[j, c]
            for j in range(k2):
                d = dh[j] if h[j] > 0 else np.float32(0.01) * dh[j]
                for c in range(k1):
                    gw2[j, c] += d * a1[i, c]
                    ga1[i, c] += d * w2[j, c]
        return o

    @numba.njit(cache=False, fastmath=True, nogil=True)
    def mlp_tiles(a1t, w2, b2, w3, b3, gt, gw2, gw3, ga1t):
        """The same on tiles of points, the points innermost: a1t (tiles, h1, P),
        gt (tiles, out, P), ga1t like a1t."""
        n_tiles, k1, p = a1t.shape
        k2, k3 = w2.shape[0], w3.shape[0]
        slope = np.float32(0.01)
        h = np.empty((k2, p), np.float32)
        o = np.empty((k3, p), np.float32)
        dh = np.empty((k2, p), np.float32)
        for t in range(n_tiles):
            a, g, ga = a1t[t], gt[t], ga1t[t]
            for j in range(k2):
                for q in range(p):
                    h[j, q] = b2[j]
                for c in range(k1):
                    w = w2[j, c]
                    for q in range(p):
                        h[j, q] += w * a[c, q]
                for q in range(p):
                    if h[j, q] < 0:
                        h[j, q] *= slope
            for j in range(k3):
                for q in range(p):
                    o[j, q] = b3[j]
                for c in range(k2):
                    w = w3[j, c]
                    for q in range(p):
                        o[j, q] += w * h[c, q]
            dh[:] = 0
            for j in range(k3):
                for c in range(k2):
                    acc = np.float32(0)
                    w = w3[j, c]
                    for q in range(p):
                        acc += g[j, q] * h[c, q]
                        dh[c, q] += g[j, q] * w
                    gw3[j, c] += acc
            for j in range(k2):
                for q in range(p):
                    if h[j, q] < 0:
                        dh[j, q] *= slope
                for c in range(k1):
                    acc = np.float32(0)
                    w = w2[j, c]
                    for q in range(p):
                        acc += dh[j, q] * a[c, q]
                        ga[c, q] += dh[j, q] * w
                    gw2[j, c] += acc
        return o

    @numba.njit(cache=False, fastmath=True, nogil=True)
    def mlp_block4(a1, w2, b2, w3, b3, g, gw2, gw3, ga1):
        """The same, 4 points at a time: each weight loaded once for the 4 (register
        blocking over points, the channels innermost)."""
        slope = np.float32(0.01)
        n, k1 = a1.shape
        k2 = w2.shape[0]
        k3 = w3.shape[0]
        h = np.empty((4, k2), np.float32)
        dh = np.empty((4, k2), np.float32)
        o = np.empty((4, k3), np.float32)
        for i in range(0, n - 3, 4):
            x0 = a1[i]
            x1 = a1[i + 1]
            x2 = a1[i + 2]
            x3 = a1[i + 3]
            for j in range(k2):
                w = w2[j]
                s0 = b2[j]
                s1 = b2[j]
                s2 = b2[j]
                s3 = b2[j]
                for c in range(k1):
                    wc = w[c]
                    s0 += wc * x0[c]
                    s1 += wc * x1[c]
                    s2 += wc * x2[c]
                    s3 += wc * x3[c]
                h[0, j] = s0 if s0 > 0 else slope * s0
                h[1, j] = s1 if s1 > 0 else slope * s1
                h[2, j] = s2 if s2 > 0 else slope * s2
                h[3, j] = s3 if s3 > 0 else slope * s3
            for j in range(k3):
                w = w3[j]
                for r in range(4):
                    s = b3[j]
                    for c in range(k2):
                        s += w[c] * h[r, c]
                    o[r, j] = s
            for r in range(4):
                for c in range(k2):
                    dh[r, c] = 0
            for j in range(k3):
                w = w3[j]
                gw = gw3[j]
                g0 = g[i, j]
                g1 = g[i + 1, j]
                g2 = g[i + 2, j]
                g3 = g[i + 3, j]
                for c in range(k2):
                    gw[c] += g0 * h[0, c] + g1 * h[1, c] + g2 * h[2, c] + g3 * h[3, c]
                    dh[0, c] += g0 * w[c]
                    dh[1, c] += g1 * w[c]
                    dh[2, c] += g2 * w[c]
                    dh[3, c] += g3 * w[c]
            y0 = ga1[i]
            y1 = ga1[i + 1]
            y2 = ga1[i + 2]
            y3 = ga1[i + 3]
            for j in range(k2):
                d0 = dh[0, j] if h[0, j] > 0 else slope * dh[0, j]
                d1 = dh[1, j] if h[1, j] > 0 else slope * dh[1, j]
                d2 = dh[2, j] if h[2, j] > 0 else slope * dh[2, j]
                d3 = dh[3, j] if h[3, j] > 0 else slope * dh[3, j]
                w = w2[j]
                gw = gw2[j]
                for c in range(k1):
                    gw[c] += d0 * x0[c] + d1 * x1[c] + d2 * x2[c] + d3 * x3[c]
                    y0[c] += d0 * w[c]
                    y1[c] += d1 * w[c]
                    y2[c] += d2 * w[c]
                    y3[c] += d3 * w[c]
        return o

    rng = np.random.default_rng(0)
    a1 = rng.standard_normal((n, h1), np.float32)
    w2 = rng.standard_normal((h2, h1), np.float32)
    b2 = rng.standard_normal(h2, np.float32)
    w3 = rng.standard_normal((out, h2), np.float32)
    b3 = rng.standard_normal(out, np.float32)
    g = rng.standard_normal((n, out), np.float32)
    flops = 3 * 2 * n * (h1 * h2 + h2 * out)     # forward, input and weight gradients

    def loop():
        mlp_loop(a1, w2, b2, w3, b3, g, np.zeros_like(w2), np.zeros_like(w3),
                 np.zeros_like(a1))

    ta1, tw2, tb2, tw3, tb3, tg = (torch.from_numpy(x) for x in (a1, w2, b2, w3, b3, g))

    def batched():
        h = torch.nn.functional.leaky_relu(torch.addmm(tb2, ta1, tw2.t()), 0.01)
        torch.addmm(tb3, h, tw3.t())
        dh = tg @ tw3
        tg.t() @ h
        dh = dh * torch.where(h > 0, 1.0, 0.01)
        dh.t() @ ta1
        dh @ tw2

    th = torch.randn(n, h2)

    def products_only():
        torch.addmm(tb2, ta1, tw2.t())
        torch.addmm(tb3, th, tw3.t())
        dh = tg @ tw3
        tg.t() @ th
        dh.t() @ ta1
        dh @ tw2

    tile = TILE_POINTS
    a1t = np.ascontiguousarray(a1[: n // tile * tile].reshape(-1, tile, h1).transpose(0, 2, 1))
    gt = np.ascontiguousarray(g[: n // tile * tile].reshape(-1, tile, out).transpose(0, 2, 1))

    def tiles():
        mlp_tiles(a1t, w2, b2, w3, b3, gt, np.zeros_like(w2), np.zeros_like(w3),
                  np.zeros_like(a1t))

    def block4():
        mlp_block4(a1, w2, b2, w3, b3, g, np.zeros_like(w2), np.zeros_like(w3),
                   np.zeros_like(a1))

    rates = {"numba loop over points": best_rate(loop, flops),
             f"numba, tiles of {tile} points innermost": best_rate(tiles, flops),
             "numba, blocks of 4 points": best_rate(block4, flops),
             "torch batched, with the activations": best_rate(batched, flops),
             "torch batched, products only": best_rate(products_only, flops)}
    for k, v in rates.items():
        print(f"[loop-mlp] {n} points, MLP {h1}->{h2}->{out} forward+backward: {k} "
              f"{v / 1e9:.1f} GFLOP/s")
    return rates
