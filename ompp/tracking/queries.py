"""Queries (t, x, y): read from files (.npy (Q, 3) or .txt / .csv rows ``t, x, y``, or the
columns a header row names) or made
on a grid of one frame (every pixel, an even grid of about n points, or CoTracker's
``grid_size`` x ``grid_size``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ompp.common.checks import existing_path, real_array
from ompp.common.errors import OmppInputError


def _header(line: str) -> bool:
    """Whether a first text row is a header: none of its fields parses as a number ("t, x,
    y"). "1e+00" and "nan" parse (a NaN row is data, rejected later as such); "0 ten 10"
    is a damaged row, not a header."""
    def number(v: str) -> bool:
        try:
            float(v)
        except ValueError:
            return False
        return True
    return not any(number(v) for v in line.split())


HEADER_NAMES = {"t": "t", "frame": "t", "time": "t", "x": "x", "y": "y"}
"""Column names a header row of a query file may use (any order, any case)."""


def _header_order(path: Path, line: str) -> list[int]:
    """The column of t, x and y named by a header row, or OmppInputError for names that
    are not exactly one each of t (frame), x and y."""
    names = [n.strip().lower() for n in line.split()]
    roles = [HEADER_NAMES.get(n) for n in names]
    if None in roles or sorted(roles) != ["t", "x", "y"]:
        raise OmppInputError(
            f"queries file {str(path)!r}: header {line.strip()!r}: expected the columns t "
            "(or frame), x and y, once each, in any order")
    return [roles.index(r) for r in ("t", "x", "y")]


def load_queries(path: str | Path) -> np.ndarray:
    """(Q, 3) float64 rows (t, x, y); t zero-based frame index, x, y input pixels."""
    p = existing_path(path, "queries file", "file")
    try:
        if p.suffix == ".npy":
            q = np.load(p)
        elif p.suffix in (".txt", ".csv"):
            text = p.read_text().replace(",", " ")
            rows = [ln for ln in text.splitlines()
                    if ln.strip() and not ln.lstrip().startswith("#")]
            order = [0, 1, 2]
            if rows and _header(rows[0]):
                order = _header_order(p, rows[0])   # "t, x, y", "x,y,frame", ...
                rows = rows[1:]
            q = np.array([[float(v) for v in ln.split()] for ln in rows])
            if q.ndim == 2 and q.shape[1] == 3:
                q = q[:, order]
        else:
            raise OmppInputError(f"queries file {str(p)!r}: expected .npy, .txt or .csv")
    except OmppInputError:
        raise
    except Exception as e:  # noqa: BLE001 - a damaged .npy raises many kinds (even
        # tokenize's TokenError from its header)
        raise OmppInputError(f"queries file {str(p)!r} could not be parsed as rows t, x, y: {e}")
    q = real_array(q, f"queries file {str(p)!r}")
    if q.ndim == 1 and q.size == 3:
        q = q[None]
    if q.ndim != 2 or q.shape[1] != 3 or len(q) == 0:
        raise OmppInputError(f"queries file {str(p)!r}: expected rows t, x, y (shape (Q>0, 3)), "
                             f"found shape {q.shape}")
    return q


def dense_queries(t: int, width: int, height: int, stride: int = 1) -> np.ndarray:
    """(Q, 3) queries (t, x, y) for every ``stride``-th pixel of frame t, row-major."""
    ys, xs = np.mgrid[0:height:stride, 0:width:stride]
    return np.stack([np.full(xs.size, t), xs.ravel(), ys.ravel()], 1).astype(np.float64)


def grid_queries(t: int, size: tuple[int, int], n: int) -> np.ndarray:
    """About ``n`` (t, x, y) queries on an even grid of frame t of ``size`` (width, height),
    one at the centre of each cell, so the grid keeps the frame's aspect ratio."""
    w, h = size
    cols = max(1, round(math.sqrt(n * w / h)))
    rows = max(1, round(n / cols))
    ys, xs = np.meshgrid((np.arange(rows) + 0.5) * h / rows - 0.5,
                         (np.arange(cols) + 0.5) * w / cols - 0.5, indexing="ij")
    return np.stack([np.full(xs.size, float(t)), xs.ravel(), ys.ravel()], 1)


GRID_MARGIN = 1 / 64
"""Inset of a ``grid_size`` grid from each border, as a fraction of the frame's width or
height (CoTracker's ``get_points_on_a_grid`` uses the same)."""


def square_grid(grid_size: int, width: int, height: int, t: int = 0) -> np.ndarray:
    """(grid_size**2, 3) queries (t, x, y): ``grid_size`` columns by ``grid_size`` rows
    evenly spaced over frame t, inset by ``GRID_MARGIN`` of the frame, row-major (CoTracker's
    ``grid_size``)."""
    if isinstance(grid_size, bool) or not isinstance(grid_size, (int, np.integer)) \
            or grid_size < 1:
        raise OmppInputError(f"grid size: expected a whole number of at least 1, found "
                             f"{grid_size!r}")
    if grid_size > max(width, height):
        # more grid columns than pixels only repeats points (and a million squared is 7 TiB)
        raise OmppInputError(f"grid size {grid_size}: expected at most {max(width, height)}, "
                             f"the {width}x{height} frame's longer side in pixels")
    mx, my = GRID_MARGIN * width, GRID_MARGIN * height
    if grid_size > 1:
        xs = np.linspace(mx, width - 1 - mx, grid_size)
        ys = np.linspace(my, height - 1 - my, grid_size)
    else:
        xs, ys = np.array([(width - 1) / 2]), np.array([(height - 1) / 2])
    gy, gx = np.meshgrid(ys, xs, indexing="ij")
    return np.stack([np.full(gx.size, float(t)), gx.ravel(), gy.ravel()], 1)


def occlusion_grid_shape(size: tuple[int, int], cells: int) -> tuple[int, int]:
    """(rows, columns) of ``occlusion_grid``: ``cells`` columns (at least 2) and the rows
    that keep the frame's aspect ratio."""
    w, h = size
    gw = max(2, cells)
    return max(2, round(gw * h / w)), gw


def occlusion_grid(n_frames: int, size: tuple[int, int], cells: int) -> np.ndarray:
    """(gh * gw, 3) queries (t, x, y) on a grid of the middle frame."""
    gh, gw = occlusion_grid_shape(size, cells)
    w, h = size
    ys, xs = np.meshgrid(np.linspace(0, h - 1, gh), np.linspace(0, w - 1, gw), indexing="ij")
    t = np.full(xs.size, n_frames // 2, np.float64)
    return np.stack([t, xs.ravel(), ys.ravel()], 1)
