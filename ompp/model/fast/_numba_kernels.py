"""The numba loops behind ``ompp.model.fast.kernels`` (imported only when numba is installed and
first
needed; see there). Arrays are float32 and every constant is a float32, so that no loop
falls back to float64 arithmetic (which also stops it from vectorising)."""

from __future__ import annotations

import numba
import numpy as np

# reassociation and contraction let the channel loops vectorise and fuse multiply-adds; no
# finite-math flags, so a NaN or an infinity still reaches the loss and its check
_FLAGS = {"reassoc", "contract", "nsz", "arcp"}
_jit = numba.njit(cache=True, fastmath=_FLAGS, nogil=True)
# helpers are inlined into the loops: a call per point that passes array views costs
# reference counting on every view, several times the arithmetic itself
_inline = numba.njit(cache=True, fastmath=_FLAGS, nogil=True, inline="always")

ONE = np.float32(1.0)
ZERO = np.float32(0.0)


@_inline
def _knots(r, i, base, n_control, min_increment, out):
    """Sorted knots from the increments r[i, base : base + B] (as ompp.model.piecewise)."""
    half = n_control // 2
    acc = ZERO
    for j in range(half):
        acc += r[i, base + j] + min_increment
        out[half - 1 - j] = -acc
    acc = ZERO
    for j in range(half):
        acc += r[i, base + half + j] + min_increment
        out[half + j] = acc


@_inline
def _knots_and_piece(z, r, i, n_control, min_increment, inverse, a, b):
    """Fill a (input knots) and b (output knots) of point i from its sigmoid outputs r and
    return z's piece: 0 the left tail, B the right tail, k between knots k - 1 and k. The
    inverse map swaps the two knot sets."""
    _knots(r, i, n_control if inverse else 0, n_control, min_increment, a)
    _knots(r, i, 0 if inverse else n_control, n_control, min_increment, b)
    idx = 0
    for k in range(n_control):
        if z >= a[k]:
            idx += 1
    return idx


@_inline
def _tail_slope(r, i, column, max_slope, min_increment, inverse):
    """An outer slope k of point i (column 2B: left, 2B + 1: right), 1 / k for the inverse."""
    k = max_slope * r[i, column] + min_increment
    return ONE / k if inverse else k


@_jit
def pwl_forward(z, r, n_control, min_increment, max_slope, inverse, y):
    """y (N,) from z (N,) and the sigmoid outputs r (N, 2B+2); the inverse map swaps the
    roles of the two knot sets and inverts the slopes."""
    a = np.empty(n_control, np.float32)
    b = np.empty(n_control, np.float32)
    last = n_control - 1
    for i in range(z.shape[0]):
        zi = z[i]
        idx = _knots_and_piece(zi, r, i, n_control, min_increment, inverse, a, b)
        if idx == 0:
            sl = _tail_slope(r, i, 2 * n_control, max_slope, min_increment, inverse)
            y[i] = sl * (zi - a[0]) + b[0]
        elif idx == n_control:
            sr = _tail_slope(r, i, 2 * n_control + 1, max_slope, min_increment, inverse)
            y[i] = sr * (zi - a[last]) + b[last]
        else:
            lo = idx - 1
            y[i] = (zi - a[lo]) * (b[lo + 1] - b[lo]) / (a[lo + 1] - a[lo]) + b[lo]


@_jit
def pwl_backward(z, r, g, n_control, min_increment, max_slope, inverse, grad_z, grad_logits):
    """Gradients with respect to z and to the logits whose sigmoid is r."""
    half = n_control // 2
    last = n_control - 1
    nk = r.shape[1]
    a = np.empty(n_control, np.float32)
    b = np.empty(n_control, np.float32)
    ga = np.empty(n_control, np.float32)   # gradient of the input knots a
    gb = np.empty(n_control, np.float32)   # ... and of the output knots b
    a_base = n_control if inverse else 0
    b_base = 0 if inverse else n_control
    for i in range(z.shape[0]):
        zi, gi = z[i], g[i]
        idx = _knots_and_piece(zi, r, i, n_control, min_increment, inverse, a, b)
        for k in range(n_control):
            ga[k] = ZERO
            gb[k] = ZERO
        grad_r = grad_logits[i]
        for k in range(nk):
            grad_r[k] = ZERO
        if idx == 0:
            sl = _tail_slope(r, i, 2 * n_control, max_slope, min_increment, inverse)
            grad_z[i] = gi * sl
            ga[0] = -sl * gi
            gb[0] = gi
            g_slope = (zi - a[0]) * gi
            # d(1/k)/dk = -1/k^2 for the inverse map
            grad_r[2 * n_control] = max_slope * (-g_slope * sl * sl if inverse else g_slope)
        elif idx == n_control:
            sr = _tail_slope(r, i, 2 * n_control + 1, max_slope, min_increment, inverse)
            grad_z[i] = gi * sr
            ga[last] = -sr * gi
            gb[last] = gi
            g_slope = (zi - a[last]) * gi
            grad_r[2 * n_control + 1] = max_slope * (-g_slope * sr * sr if inverse
                                                      else g_slope)
        else:
            lo = idx - 1
            span = a[lo + 1] - a[lo]
            s = (b[lo + 1] - b[lo]) / span
            t = (zi - a[lo]) / span
            grad_z[i] = gi * s
            ga[lo] = gi * s * (t - ONE)
            ga[lo + 1] = -gi * s * t
            gb[lo] = gi * (ONE - t)
            gb[lo + 1] = gi * t
        # knots to increments: knot j < half is minus the sum of increments half-1-j ..
        # half-1 of its set, knot half+j the sum of increments half .. half+j
        for which in range(2):
            gk = ga if which == 0 else gb
            base = a_base if which == 0 else b_base
            acc = ZERO
            for j in range(half):
                acc += gk[j]
                grad_r[base + half - 1 - j] = -acc
            acc = ZERO
            for j in range(half - 1, -1, -1):
                acc += gk[half + j]
                grad_r[base + half + j] = acc
        for k in range(nk):   # through the sigmoid
            grad_r[k] *= r[i, k] * (ONE - r[i, k])


@_inline
def _corner(c, side):
    """Lower node and fraction of a coordinate in [-1, 1] on a corner-aligned grid, clamped
    at the border (grid_sample's align_corners=True, padding_mode="border")."""
    s = side - 1
    p = (c + ONE) * np.float32(0.5 * s)
    if p < ZERO:
        p = ZERO
    elif p > s:
        p = np.float32(s)
    lo = min(int(np.floor(p)), max(s - 1, 0))
    return lo, p - np.float32(lo)


@_inline
def _cell(u, v, side, offset):
    """Rows of the cell's lower corners in a side x side grid stored row-major from row
    ``offset`` (r0 = (v0, u0), r0 + 1, r2 = (v0 + 1, u0), r2 + 1), the fractions and the
    four bilinear weights."""
    u0, fu = _corner(u, side)
    v0, fv = _corner(v, side)
    r0 = offset + v0 * side + u0
    return (r0, r0 + side, fu, fv, (ONE - fu) * (ONE - fv), fu * (ONE - fv),
            (ONE - fu) * fv, fu * fv)


@_jit
def grid_forward(table, u, v, extra, sides, offsets, lin_u, lin_v, slope, out):
    """out = the weighted rows (ompp.model.fast.fused_ops.grid_rows), through a leaky ReLU of
    negative slope ``slope`` when slope >= 0."""
    n, d = out.shape
    for i in range(n):
        ui, vi = u[i], v[i]
        o = out[i]
        te = table[extra[i]]
        for c in range(d):
            o[c] = te[c]
        if lin_u >= 0:
            tu, tv = table[lin_u], table[lin_v]
            for c in range(d):
                o[c] += ui * tu[c] + vi * tv[c]
        for lvl in range(sides.shape[0]):
            side = sides[lvl]
            r0, r2, fu, fv, w0, w1, w2, w3 = _cell(ui, vi, side, offsets[lvl])
            for c in range(d):
                o[c] += (w0 * table[r0, c] + w1 * table[r0 + 1, c] + w2 * table[r2, c]
                         + w3 * table[r2 + 1, c])
        if slope >= ZERO:
            for c in range(d):
                if o[c] < ZERO:
                    o[c] *= slope


@_jit
def grid_backward(table, u, v, extra, sides, offsets, lin_u, lin_v, slope, out, g,
                  grad_table, grad_u, grad_v):
    """Gradients of grid_forward; ``out`` is its output (its sign gives the leaky ReLU's
    slope)."""
    n, d = g.shape
    gi = np.empty(d, np.float32)
    for i in range(n):
        ui, vi = u[i], v[i]
        for c in range(d):
            gi[c] = g[i, c]
            if slope >= ZERO and out[i, c] <= ZERO:
                gi[c] *= slope
        gu = ZERO
        gv = ZERO
        q = grad_table[extra[i]]
        for c in range(d):
            q[c] += gi[c]
        if lin_u >= 0:
            qu, qv = grad_table[lin_u], grad_table[lin_v]
            tu, tv = table[lin_u], table[lin_v]
            for c in range(d):
                gc = gi[c]
                qu[c] += ui * gc
                qv[c] += vi * gc
                gu += tu[c] * gc
                gv += tv[c] * gc
        inside_u = ui > -ONE and ui < ONE
        inside_v = vi > -ONE and vi < ONE
        for lvl in range(sides.shape[0]):
            side = sides[lvl]
            r0, r2, fu, fv, w0, w1, w2, w3 = _cell(ui, vi, side, offsets[lvl])
            d0 = ZERO
            d1 = ZERO
            d2 = ZERO
            d3 = ZERO
            # rows indexed in place, not as views: a view per row costs reference counting
            for c in range(d):
                gc = gi[c]
                grad_table[r0, c] += w0 * gc
                grad_table[r0 + 1, c] += w1 * gc
                grad_table[r2, c] += w2 * gc
                grad_table[r2 + 1, c] += w3 * gc
                d0 += table[r0, c] * gc
                d1 += table[r0 + 1, c] * gc
                d2 += table[r2, c] * gc
                d3 += table[r2 + 1, c] * gc
            half = np.float32(0.5 * (side - 1))
            if inside_u:
                gu += ((ONE - fv) * (d1 - d0) + fv * (d3 - d2)) * half
            if inside_v:
                gv += ((ONE - fu) * (d2 - d0) + fu * (d3 - d1)) * half
        grad_u[i] = gu
        grad_v[i] = gv


@_inline
def _map_cell(p, size):
    """Lower node (clamped so that node + 1 exists where size >= 2) and fraction of a
    map-pixel coordinate p already clamped to [0, size - 1]."""
    lo = min(int(np.floor(p)), max(size - 2, 0))
    return lo, min(lo + 1, size - 1), p - np.float32(lo)


@_jit
def map_forward(maps, t, px, py, out):
    """out[i] = bilinear value of maps[t[i]] (T, h, w) at map pixel (px[i], py[i])."""
    h, w = maps.shape[1], maps.shape[2]
    # flat offsets: numba's multi-dimensional indexing costs several times as much here
    flat = maps.reshape(-1)
    for i in range(t.shape[0]):
        x0, x1, fx = _map_cell(px[i], w)
        y0, y1, fy = _map_cell(py[i], h)
        r0 = (t[i] * h + y0) * w
        r1 = (t[i] * h + y1) * w
        out[i] = ((flat[r0 + x0] * (ONE - fx) + flat[r0 + x1] * fx) * (ONE - fy)
                  + (flat[r1 + x0] * (ONE - fx) + flat[r1 + x1] * fx) * fy)


@_jit
def map_backward(maps, t, px, py, g, grad_maps, grad_px, grad_py):
    """Gradients of map_forward: scattered into grad_maps (T, h, w, zero on entry), and
    with respect to the coordinates (the fractions' derivatives; the lower node is
    piecewise constant)."""
    h, w = maps.shape[1], maps.shape[2]
    # flat offsets: a three-index ``+=`` ran 7x slower than this (numba 0.68, 64k points)
    flat = maps.reshape(-1)
    grad = grad_maps.reshape(-1)
    for i in range(t.shape[0]):
        x0, x1, fx = _map_cell(px[i], w)
        y0, y1, fy = _map_cell(py[i], h)
        gi = g[i]
        r0 = (t[i] * h + y0) * w
        r1 = (t[i] * h + y1) * w
        m00, m01, m10, m11 = flat[r0 + x0], flat[r0 + x1], flat[r1 + x0], flat[r1 + x1]
        grad[r0 + x0] += gi * (ONE - fx) * (ONE - fy)
        grad[r0 + x1] += gi * fx * (ONE - fy)
        grad[r1 + x0] += gi * (ONE - fx) * fy
        grad[r1 + x1] += gi * fx * fy
        grad_px[i] = gi * ((ONE - fy) * (m01 - m00) + fy * (m11 - m10))
        grad_py[i] = gi * ((ONE - fx) * (m10 - m00) + fx * (m11 - m01))
