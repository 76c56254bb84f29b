"""The fit against chained optical flow, point by point: where each is within a few pixels
of the truth, on the frames where the chain's own forward-backward checks pass (its flows
there are consistent, so a fit of the same flows should do as well) and where they fail,
split by distance from the query frame; and how much of each method's AJ is lost to its
positions and how much to its visibility.

Every figure is on the TAP-Vid scoring raster (256 x 256), on ground-truth visible frames
that the query mode scores. Inputs follow the library convention: queries (Q, 3) (t, x, y),
tracks (Q, T, 2) (x, y) in pixels of a ``width`` x ``height`` frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ompp.evaluation.metrics import Truth, evaluation_mask, tapvid_metrics, to_tapvid_raster

WITHIN_PX = (1, 2, 4, 8)
"""Distances (raster pixels, strict ``<``) at which "within" is counted."""

DISTANCE_BINS = ((1, 3), (4, 7), (8, 15), (16, 31), (32, 10**9))
"""Frames from the query, inclusive ranges: near the query the chain has had few chances
to drift, far from it many."""

METHODS = ("chain", "fit")
PREFIX = "vs_chain"
"""Keys of a comparison are ``vs_chain/<subset>/<method>/<figure>`` and ``vs_chain/<subset>/n``
(subsets ``pass``, ``pass:1-3`` ..., ``fail``): flat, so that they sit in ``Scores.detail``
and the eval JSON without a new layout."""


def _subsets(queries: np.ndarray, gt_occ: np.ndarray, chain_lost: np.ndarray, mode: str
             ) -> dict[str, np.ndarray]:
    """(Q, T) bool masks of the scored, ground-truth visible frames: all where the chain's
    checks pass, each distance bin of those, and where they fail."""
    n = gt_occ.shape[1]
    base = evaluation_mask(queries[:, 0], n, mode) & ~np.asarray(gt_occ, bool)
    dist = np.abs(np.arange(n)[None] - np.round(queries[:, :1]).astype(np.int64))
    ok = base & ~np.asarray(chain_lost, bool)
    out = {"pass": ok}
    for lo, hi in DISTANCE_BINS:
        if lo < n:
            out[f"pass:{lo}-{min(hi, n - 1)}"] = ok & (dist >= lo) & (dist <= hi)
    out["fail"] = base & np.asarray(chain_lost, bool)
    out["all"] = base
    return out


def chain_comparison(truth: Truth, fit_tracks: np.ndarray, chain_tracks: np.ndarray,
                     chain_lost: np.ndarray, mode: str) -> dict[str, float]:
    """Flat {key: value} of the comparison (keys: ``PREFIX``): per subset, its size ``n``
    and for each method the percentage within each of ``WITHIN_PX`` and the median error
    (raster pixels; NaN for an empty subset). Tracks (Q, T, 2) (x, y) in the truth's
    pixels; ``chain_lost`` (Q, T) bool: the chain's checks failed at or before this frame
    (its occlusion flag)."""
    queries, gt, gt_occ = truth.queries, truth.tracks, truth.occluded
    width, height = truth.width, truth.height
    g = to_tapvid_raster(np.asarray(gt, np.float64), width, height)
    err = {m: np.linalg.norm(to_tapvid_raster(np.asarray(t, np.float64), width, height) - g,
                             axis=-1)
           for m, t in zip(METHODS, (chain_tracks, fit_tracks))}
    out: dict[str, float] = {}
    for name, mask in _subsets(queries, gt_occ, chain_lost, mode).items():
        out[f"{PREFIX}/{name}/n"] = float(mask.sum())
        for m in METHODS:
            e = err[m][mask]
            for px in WITHIN_PX:
                out[f"{PREFIX}/{name}/{m}/within_{px}"] = (
                    100.0 * float((e < px).mean()) if e.size else float("nan"))
            out[f"{PREFIX}/{name}/{m}/median_px"] = float(np.median(e)) if e.size else float(
                "nan")
    return out


@dataclass(frozen=True)
class AJSplit:
    """One method's AJ and what it would be with the truth's visibility (so its loss there
    is what visibility cost it) or with the truth's positions where visible (what positions
    cost it)."""

    AJ: float
    AJ_exact_visibility: float
    AJ_exact_positions: float

    @property
    def visibility_cost(self) -> float:
        return self.AJ_exact_visibility - self.AJ

    @property
    def position_cost(self) -> float:
        return self.AJ_exact_positions - self.AJ

    def as_dict(self) -> dict[str, float]:
        return dict(AJ_exact_visibility=self.AJ_exact_visibility,
                    AJ_exact_positions=self.AJ_exact_positions)


def aj_split(truth: Truth, tracks: np.ndarray, occluded: np.ndarray, mode: str) -> AJSplit:
    """``AJSplit`` of one method's (Q, T, 2) tracks and (Q, T) occlusion on one video."""
    def aj(t, o):
        return tapvid_metrics(truth, t, o, mode)["AJ"]

    gt, gt_occ = truth.tracks, truth.occluded
    exact = np.where(np.asarray(gt_occ, bool)[..., None], tracks, gt)
    return AJSplit(aj(tracks, occluded), aj(tracks, gt_occ), aj(exact, occluded))


def _cell(v: float | None, width: int = 7) -> str:
    return f"{v:>{width}.1f}" if v is not None and np.isfinite(v) else f"{'-':>{width}}"


def format_comparison(rows: dict[str, dict[str, float]]) -> str:
    """A text table from {video: detail} holding ``chain_comparison`` keys and, per method,
    ``aj_split`` figures under ``vs_chain/aj/<method>/AJ``, ``.../AJ_exact_visibility``,
    ``.../AJ_exact_positions``; its last block is the mean over the videos."""
    subsets = []
    for d in rows.values():
        for k in d:
            if k.startswith(PREFIX + "/") and k.endswith("/n"):
                s = k.split("/")[1]
                if s not in subsets:
                    subsets.append(s)
    head = (f"{'subset':<12}{'n':>7}  " + "".join(f"{'ch<' + str(p):>7}" for p in WITHIN_PX)
            + f"{'ch med':>7}  " + "".join(f"{'fit<' + str(p):>7}" for p in WITHIN_PX)
            + f"{'fitmed':>7}")
    blocks = []
    videos = dict(rows)
    if len(rows) > 1:
        keys = {k for d in rows.values() for k in d}
        videos["MEAN"] = {k: float(np.nanmean([d.get(k, np.nan) for d in rows.values()]))
                          if any(np.isfinite(d.get(k, np.nan)) for d in rows.values())
                          else float("nan") for k in keys}
    for video, d in videos.items():
        lines = [f"{video}", head]
        for s in subsets:
            p = f"{PREFIX}/{s}"
            line = f"{s:<12}{d.get(p + '/n', float('nan')):>7.0f}  "
            for m in METHODS:
                line += "".join(_cell(d.get(f"{p}/{m}/within_{px}")) for px in WITHIN_PX)
                line += _cell(d.get(f"{p}/{m}/median_px")) + "  "
            lines.append(line.rstrip())
        for m in METHODS:
            aj = d.get(f"{PREFIX}/aj/{m}/AJ")
            if aj is None:
                continue
            vis = d.get(f"{PREFIX}/aj/{m}/AJ_exact_visibility")
            pos = d.get(f"{PREFIX}/aj/{m}/AJ_exact_positions")
            lines.append(f"  {m:<6} AJ {_cell(aj, 5)}: exact visibility {_cell(vis, 5)} "
                         f"(visibility costs {_cell(vis - aj, 5)}), exact positions "
                         f"{_cell(pos, 5)} (positions cost {_cell(pos - aj, 5)})")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)
