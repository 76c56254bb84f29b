"""Scores split by a label per query (for the teaching scene, the layer each query's point
lies on): which part of a video each method wins, from the tracks an evaluation kept
(``EvalTracks``, ``TRACKS_FILE`` in the fit's work folder)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ompp.evaluation.evaluate import TRACKS_FILE, EvalTracks
from ompp.evaluation.metrics import Truth, tapvid_metrics
from ompp.evaluation.scores import Scores


def load_eval_tracks(path: str | Path) -> EvalTracks:
    """The ``EvalTracks`` an evaluation wrote (``path``: the file, or a folder: the newest
    ``TRACKS_FILE`` under it, the last fit scored against chained flow there)."""
    path = Path(path)
    if path.is_dir():
        found = sorted(path.rglob(TRACKS_FILE), key=lambda p: p.stat().st_mtime)
        if not found:
            raise FileNotFoundError(f"no {TRACKS_FILE} under {path}: evaluate with the "
                                    "chained-flow baseline first")
        path = found[-1]
    with np.load(path) as f:
        return EvalTracks(**{k: f[k] for k in f.files})


def scores_by_group(tracks: EvalTracks, groups: np.ndarray, names: tuple[str, ...],
                    mode: str, size: tuple[int, int], all_name: str | None = None
                    ) -> dict[str, dict[str, Scores]]:
    """{group name: {"full": Scores, "chained-flow": Scores}}: AJ, delta_avg and OA of the
    fit and of chained flow on the queries of each group (``groups`` (Q,) int, an index
    into ``names``; groups without a query are left out), and, where ``all_name`` is
    given, on every query as a last group of that name (the headline a mean over groups
    is not: each query counted once). Positions in the pixels of a frame of ``size``
    (width, height)."""
    groups = np.asarray(groups)
    truth = Truth(tracks.queries, tracks.gt, tracks.gt_occluded, *size)
    chosen = [(name, groups == g) for g, name in enumerate(names)]
    if all_name is not None:
        chosen.append((all_name, np.ones(len(groups), bool)))
    out = {}
    for name, rows in chosen:
        if not rows.any():
            continue
        subset = np.broadcast_to(rows[:, None], tracks.gt_occluded.shape)
        out[name] = {
            method: Scores.from_dict(tapvid_metrics(truth, t, o, mode, subset=subset))
            for method, t, o in (("full", tracks.fit_tracks, tracks.fit_occluded),
                                 ("chained-flow", tracks.chain_tracks, tracks.chain_occluded))}
    return out
