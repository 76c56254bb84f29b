"""Reading query files: .npy (Q, 3) or .txt / .csv rows ``t, x, y``."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

from ompp.errors import OmppInputError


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


def load_queries(path: str | Path) -> np.ndarray:
    """(Q, 3) float64 rows (t, x, y); t zero-based frame index, x, y input pixels."""
    p = Path(path)
    if not p.exists():
        raise OmppInputError(f"queries file {str(p)!r} does not exist")
    try:
        if p.suffix == ".npy":
            q = np.load(p)
        elif p.suffix in (".txt", ".csv"):
            text = p.read_text().replace(",", " ")
            rows = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
            if rows and _header(rows[0]):
                rows = rows[1:]  # a header such as "t, x, y"
            q = np.array([[float(v) for v in ln.split()] for ln in rows])
        else:
            raise OmppInputError(f"queries file {str(p)!r}: expected .npy, .txt or .csv")
    except (ValueError, EOFError, OSError, pickle.UnpicklingError) as e:
        # np.load of a zero-byte or damaged .npy raises any of these
        if isinstance(e, OmppInputError):
            raise
        raise OmppInputError(f"queries file {str(p)!r} could not be parsed as rows t, x, y: {e}")
    q = np.asarray(q, np.float64)
    if q.ndim == 1 and q.size == 3:
        q = q[None]
    if q.ndim != 2 or q.shape[1] != 3 or len(q) == 0:
        raise OmppInputError(f"queries file {str(p)!r}: expected rows t, x, y (shape (Q>0, 3)), "
                             f"found shape {q.shape}")
    return q
