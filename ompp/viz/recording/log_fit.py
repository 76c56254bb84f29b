"""What ``Recorder`` logs while a fit runs: every step's record (loss terms, learning rates,
gradient norms, correspondences), the model's snapshots and the fit's residuals."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ompp.common.units import REFERENCE_HEIGHT, scaled_threshold
from ompp.fit.records import StepRecord
from ompp.viz.recording.entities import (CORRESPONDENCES, DEPTH, GRAD_NORM, LOG_LOSS, LOSS, LR,
                                         OCCLUDED_RGB, OCCLUSION, RESIDUAL_BY_FRAME, RESIDUALS,
                                         VISIBLE_RGB)
from ompp.viz.recording.images import _scale

if TYPE_CHECKING:
    from ompp.tracking.inference import Snapshot


class FitLog:
    """The fit's part of ``Recorder``: step records, snapshots, residuals.

    A mixin of ``Recorder``: it logs through the recorder's ``stream``, ``rr`` and ``cfg``
    and its ``image``, ``points``, ``lines`` and ``series``."""

    def replay_history(self, history: list[StepRecord]) -> None:
        """The per-step scalars of a fit resumed from a checkpoint, so that the recording of
        a rerun shows the whole fit, not only its last steps."""
        for record in history:
            self.fit_step(record)

    def fit_step(self, record: StepRecord) -> None:
        """Scalars of one step: each loss term (and its log10, which the default view plots:
        the first steps' spike would flatten a linear plot), learning rates, gradient norms
        and correspondence counts, at ``record.step`` on the iteration timeline."""
        rr = self.rr
        self._at(iteration=record.step)
        for group, values in ((LOSS, record.losses), (LR, record.lrs),
                              (GRAD_NORM, record.grad_norms)):
            for k, v in values.items():
                if math.isfinite(v):
                    self.stream.log(f"{group}/{k}", rr.Scalars(float(v)))
                    if group == LOSS and v > 0:
                        self.stream.log(f"{LOG_LOSS}/{k}", rr.Scalars(math.log10(v)))
        self.stream.log(f"{CORRESPONDENCES}/flow", rr.Scalars(float(record.n_flow)))
        self.stream.log(f"{CORRESPONDENCES}/longterm", rr.Scalars(float(record.n_longterm)))

    def snapshot_due(self, step: int, last: bool = False) -> bool:
        return self.cfg.every > 0 and (last or step % self.cfg.every == 0)

    def snapshot_model(self, step: int, model, inference, probe=None) -> None:
        """Track ``cfg.occlusion_grid`` and ``cfg.track_points`` with ``model`` (a
        ``TrackerModel``) under ``inference`` (an ``InferenceConfig``), and the flow probe
        ``probe`` if given, and log the result as ``snapshot`` does."""
        from ompp.tracking.inference import snapshot
        snap = snapshot(model, inference, self.cfg.occlusion_grid, self.cfg.track_points, probe)
        self.snapshot(step, snap, (model.cam.width, model.cam.height))

    def snapshot(self, step: int, snap: Snapshot, size: tuple[int, int]) -> None:
        """A ``Snapshot`` of the model at ``step`` (made by ``ompp.tracking.inference.snapshot``
        with
        ``cfg.occlusion_grid`` and ``cfg.track_points``) on a ``size`` (w, h) frame: depth
        maps, the occlusion grid per frame, and the grid's tracks."""
        self._depth(DEPTH, snap.depth, iteration=step)
        for t in range(snap.occlusion.shape[2]):
            self._at(step, t)
            self.stream.log(OCCLUSION, self.rr.SegmentationImage(
                snap.occlusion[:, :, t].astype(np.uint8)))
        self.tracks(snap.tracks, snap.occluded, size, iteration=step)
        if snap.residuals is not None:
            self.residuals(step, snap.residuals, size, snap.depth.shape[0])

    def residuals(self, step: int, res, size: tuple[int, int], n_frames: int) -> None:
        """Flow residuals (``ompp.tracking.inference.Residuals``) at ``step``: each frame's mean
        miss
        as a bar chart (``RESIDUAL_BY_FRAME``, bar t = frame t) and the probe points over
        each frame coloured from green (no miss) to red (``cfg.residual_max_px`` or more)."""
        rr = self.rr
        self._at(iteration=step)
        by_frame = res.by_frame(n_frames)
        self.stream.log(RESIDUAL_BY_FRAME, rr.BarChart(np.nan_to_num(by_frame, nan=0.0)))
        worst = scaled_threshold(self.cfg.residual_max_px, REFERENCE_HEIGHT, size[1])
        a = np.clip(res.px / worst, 0, 1)[:, None]
        cols = ((1 - a) * np.array(VISIBLE_RGB) + a * np.array(OCCLUDED_RGB)).astype(np.uint8)
        s = _scale(size, self.cfg.max_side)
        for t in range(n_frames):
            self._at(step, t)
            on = res.t == t
            self.stream.log(RESIDUALS, rr.Points2D(res.xy[on] * s, colors=cols[on],
                                                   radii=1.5))
