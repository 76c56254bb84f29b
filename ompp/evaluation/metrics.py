"""TAP-Vid metrics (AJ, delta_avg, OA; official definitions), the paper's TC and DAG.

Inputs use the library convention (queries (t, x, y), tracks (x, y) in pixels of a
``width`` x ``height`` frame); ``to_tapvid_raster`` converts to the 256x256 scoring raster,
the only place that convention appears.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ompp.common.errors import OmppInputError

@dataclass(frozen=True)
class Truth:
    """What one video's tracks are scored against: ``queries`` (Q, 3) (t, x, y), ``tracks``
    (Q, T, 2) (x, y) and ``occluded`` (Q, T) bool, in pixels of a ``width`` x ``height``
    frame (the annotations' own)."""

    queries: np.ndarray
    tracks: np.ndarray
    occluded: np.ndarray
    width: int
    height: int


THRESHOLDS = (1, 2, 4, 8, 16)
RASTER = 256


def to_tapvid_raster(xy: np.ndarray, width: int, height: int, size: int = RASTER) -> np.ndarray:
    """(..., 2) pixels (x, y) of a width x height frame -> the size x size scoring raster."""
    return xy * np.array([size / width, size / height], dtype=np.float64)


def strided_queries(points: np.ndarray, occluded: np.ndarray, stride: int = 5
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """TAP-Vid "strided" sampling: every track at frames 0, stride, .. where it is visible.

    points (N, T, 2), occluded (N, T). Returns queries (Q, 3) (t, x, y), and the matching
    ground-truth tracks (Q, T, 2) and occlusion (Q, T).
    """
    _check_tracks(points, occluded, "ground truth")
    rows, ts = [], []
    for t in range(0, points.shape[1], stride):
        vis = np.flatnonzero(~occluded[:, t])
        rows.append(vis)
        ts.append(np.full(len(vis), t))
    rows, ts = np.concatenate(rows), np.concatenate(ts)
    q = np.concatenate([ts[:, None], points[rows, ts]], axis=1)
    return q, points[rows], occluded[rows]


def first_queries(points: np.ndarray, occluded: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """TAP-Vid "first" sampling: each track at its first visible frame."""
    _check_tracks(points, occluded, "ground truth")
    rows = np.flatnonzero((~occluded).any(axis=1))
    ts = np.argmax(~occluded[rows], axis=1)
    q = np.concatenate([ts[:, None], points[rows, ts]], axis=1)
    return q, points[rows], occluded[rows]


def _check_tracks(tracks: np.ndarray, occluded: np.ndarray, what: str) -> None:
    if tracks.ndim != 3 or tracks.shape[-1] != 2:
        raise OmppInputError(f"{what} tracks: expected shape (Q, T, 2), got {tracks.shape}")
    if occluded.shape != tracks.shape[:2]:
        raise OmppInputError(f"{what} occlusion: expected shape {tracks.shape[:2]}, got "
                             f"{occluded.shape}")
    if tracks.shape[0] == 0 or tracks.shape[1] == 0:
        raise OmppInputError(f"{what} tracks are empty ({tracks.shape}): no score without data")


def evaluation_mask(query_t: np.ndarray, n_frames: int, mode: str) -> np.ndarray:
    """(Q, T) bool of scored frames: after the query ("first") or all but it ("strided")."""
    frames = np.arange(n_frames)[None]
    qt = np.round(query_t).astype(np.int64)[:, None]
    if mode == "first":
        return frames > qt
    if mode == "strided":
        return frames != qt
    raise OmppInputError(f"unknown query mode {mode!r}: expected 'first' or 'strided'")


def reappearance_mask(query_t: np.ndarray, gt_occluded: np.ndarray) -> np.ndarray:
    """(Q, T) bool: the frames of each track that lie beyond a ground-truth occlusion as
    seen from its query frame (later frames after a hidden one, earlier frames before
    one). There a tracker must find the point again after losing sight of it: what a
    chain of flows cannot do. (Q,) query frames, (Q, T) bool occluded."""
    occ = np.asarray(gt_occluded, bool)
    n = occ.shape[1]
    t = np.arange(n)[None]
    qt = np.round(query_t).astype(np.int64)[:, None]
    after = np.where(t > qt, occ, False)
    before = np.where(t < qt, occ, False)
    # a hidden frame strictly between the query and t, on t's side
    seen_after = np.cumsum(after, axis=1) - after > 0
    seen_before = (np.cumsum(before[:, ::-1], axis=1) - before[:, ::-1] > 0)[:, ::-1]
    return ((t > qt) & seen_after) | ((t < qt) & seen_before)


def tapvid_metrics(truth: Truth, pred_tracks: np.ndarray, pred_occluded: np.ndarray,
                   mode: str, subset: np.ndarray | None = None) -> dict[str, float]:
    """AJ, delta_avg and OA (in percent) of one video, plus the per-threshold values.

    ``pred_tracks`` (Q, T, 2) (x, y) and ``pred_occluded`` (Q, T) in the pixels of the
    ``truth``'s frame; scored at 256x256 as TAP-Vid does, on the frames that the query
    ``mode`` (``strided`` or ``first``) scores. ``subset``: (Q, T) bool, score only these
    frames (e.g. ``reappearance_mask``).
    """
    queries, gt_tracks, gt_occluded = truth.queries, truth.tracks, truth.occluded
    width, height = truth.width, truth.height
    _check_tracks(gt_tracks, gt_occluded, "ground truth")
    _check_tracks(pred_tracks, pred_occluded, "predicted")
    if pred_tracks.shape != gt_tracks.shape:
        raise OmppInputError(f"predicted tracks {pred_tracks.shape} do not match ground truth "
                             f"{gt_tracks.shape}")
    if queries.shape != (gt_tracks.shape[0], 3):
        raise OmppInputError(f"queries: expected shape ({gt_tracks.shape[0]}, 3), got "
                             f"{queries.shape}")
    scored = evaluation_mask(queries[:, 0], gt_tracks.shape[1], mode)
    if subset is not None:
        scored = scored & np.asarray(subset, bool)
    visible = ~gt_occluded.astype(bool)
    pred_visible = ~pred_occluded.astype(bool)
    n_scored = scored.sum()
    n_vis = (visible & scored).sum()
    if n_scored == 0 or n_vis == 0:
        raise OmppInputError("no visible ground-truth point in a scored frame: no score "
                             "without data")
    gt = to_tapvid_raster(gt_tracks, width, height)
    pr = to_tapvid_raster(pred_tracks, width, height)
    dist2 = ((pr - gt) ** 2).sum(-1)
    out = {"OA": 100.0 * ((pred_visible == visible) & scored).sum() / n_scored}
    deltas, jaccards = [], []
    for thr in THRESHOLDS:
        within = dist2 < thr ** 2
        correct = within & visible
        deltas.append((correct & scored).sum() / n_vis)
        tp = (correct & pred_visible & scored).sum()
        fp = (((~visible) | (~within)) & pred_visible & scored).sum()
        jaccards.append(tp / (n_vis + fp))
        out[f"delta_{thr}"] = 100.0 * deltas[-1]
        out[f"jaccard_{thr}"] = 100.0 * jaccards[-1]
    out["delta_avg"] = 100.0 * float(np.mean(deltas))
    out["AJ"] = 100.0 * float(np.mean(jaccards))
    return {k: float(v) for k, v in out.items()}


def temporal_coherence(gt_tracks: np.ndarray, gt_occluded: np.ndarray, pred_tracks: np.ndarray,
                       width: int, height: int) -> float:
    """TC: mean L2 between predicted and true accelerations (p_k - p_j) - (p_j - p_i) over
    consecutive triplets visible in the ground truth, at 256x256."""
    _check_tracks(gt_tracks, gt_occluded, "ground truth")
    _check_tracks(pred_tracks, gt_occluded, "predicted")
    if gt_tracks.shape[1] < 3:
        raise OmppInputError(f"TC needs at least 3 frames, got {gt_tracks.shape[1]}")
    gt = to_tapvid_raster(gt_tracks, width, height)
    pr = to_tapvid_raster(pred_tracks, width, height)
    vis = ~gt_occluded.astype(bool)
    ok = vis[:, :-2] & vis[:, 1:-1] & vis[:, 2:]
    if not ok.any():
        raise OmppInputError("TC: no track is visible in three consecutive frames")

    def accel(p):
        return p[:, 2:] - 2 * p[:, 1:-1] + p[:, :-2]

    return float(np.linalg.norm(accel(pr) - accel(gt), axis=-1)[ok].mean())


def flow_disagreement(tracks: np.ndarray, occluded: np.ndarray,
                      flow_at: Callable[[int, np.ndarray], np.ndarray]) -> float:
    """DAG: mean |(p_{j+1} - p_j) - f_{j->j+1}(p_j)| over adjacent visible track points.

    ``flow_at(j, xy)`` returns the flow j -> j+1 at (N, 2) pixel positions, (N, 2).
    Pixels of the frame the flow refers to.
    """
    _check_tracks(tracks, occluded, "predicted")
    errs = []
    for j in range(tracks.shape[1] - 1):
        ok = ~occluded[:, j] & ~occluded[:, j + 1]
        if ok.any():
            p, p1 = tracks[ok, j], tracks[ok, j + 1]
            errs.append(np.linalg.norm((p1 - p) - flow_at(j, p), axis=-1))
    if not errs:
        raise OmppInputError("DAG: no track is visible in two consecutive frames")
    return float(np.concatenate(errs).mean())
