"""What ``Recorder`` logs of the tracks: the final tracks and trails with their
confidence, the queries and the ground truth where it is known."""

from __future__ import annotations

import numpy as np

from ompp.common.indices import evenly_spaced
from ompp.viz.recording.entities import (FINAL_CONFIDENCE, FINAL_TRACKS, FINAL_TRAILS,
                                         OCCLUDED_RGB, PICKED, PICKED_DEPTH, QUERIES,
                                         QUERY_RGB, TRACKS, TRAILS, TRUTH, TRUTH_RGB,
                                         VISIBLE_RGB)
from ompp.viz.recording.images import _scale


class TracksLog:
    """The tracks' part of ``Recorder``: tracks, trails, queries, truth.

    A mixin of ``Recorder``: it logs through the recorder's ``stream``, ``rr`` and ``cfg``
    and its ``image``, ``points``, ``lines`` and ``series``."""

    def tracks(self, tracks: np.ndarray, occluded: np.ndarray, size: tuple[int, int],
               iteration: int | None = None, final: bool = False,
               confidence: np.ndarray | None = None) -> None:
        """(Q, T, 2) working-pixel tracks and (Q, T) occlusion as points over the frames
        (green visible, red occluded) with trails of the last ``cfg.trail_frames`` frames;
        ``final`` ones go to ``FINAL_TRACKS`` on the frame timeline alone, and their (Q, T)
        ``confidence`` where given to ``FINAL_CONFIDENCE`` (the overlay's colours)."""
        points, trails = (FINAL_TRACKS, FINAL_TRAILS) if final else (TRACKS, TRAILS)
        if final:
            keep = evenly_spaced(len(tracks), self.cfg.final_tracks)
            tracks, occluded = tracks[keep], occluded[keep]
            if confidence is not None:
                self._confidence(tracks, confidence[keep], size)
        rr = self.rr
        s = _scale(size, self.cfg.max_side)
        vis = np.array(VISIBLE_RGB, np.uint8)
        hid = np.array(OCCLUDED_RGB, np.uint8)
        for t in range(tracks.shape[1]):
            self._at(iteration, t)
            xy = tracks[:, t] * s
            cols = np.where(occluded[:, t, None], hid, vis)
            self.stream.log(points, rr.Points2D(xy, colors=cols, radii=2.0))
            lo = max(0, t - self.cfg.trail_frames)
            if t > lo:
                self.stream.log(trails, rr.LineStrips2D(tracks[:, lo:t + 1] * s, colors=cols,
                                                        radii=0.7))

    def _confidence(self, tracks: np.ndarray, confidence: np.ndarray,
                    size: tuple[int, int]) -> None:
        from ompp.viz.overlay import confidence_colours
        s = _scale(size, self.cfg.max_side)
        for t in range(tracks.shape[1]):
            self._at(None, t)
            self.stream.log(FINAL_CONFIDENCE, self.rr.Points2D(
                tracks[:, t] * s, colors=confidence_colours(confidence[:, t]), radii=3.0))

    def queries(self, queries: np.ndarray, size: tuple[int, int]) -> None:
        """(Q, 3) queries (t, x, y) in pixels of ``size`` (w, h) frames, each drawn on its own
        frame of the frame timeline (yellow), over the frames as ``frames`` logs them."""
        q = np.asarray(queries, np.float64)
        s = _scale(size, self.cfg.max_side)
        for t in np.unique(q[:, 0].astype(int)):
            self._at(None, int(t))
            self.stream.log(QUERIES, self.rr.Points2D(q[q[:, 0] == t, 1:] * s,
                                                     colors=QUERY_RGB, radii=3.0))

    def picked(self, xy: np.ndarray, occluded: np.ndarray, depth: np.ndarray,
               surface: np.ndarray, size: tuple[int, int]) -> None:
        """One picked pixel's path (T, 2) in working pixels with its (T,) occlusion, as a
        large point over the frames (yellow visible, red hidden) on the frame timeline, and
        its depth beside the surface in front of it (``ompp.tracking.pick``) as two series."""
        s = _scale(size, self.cfg.max_side)
        for t in range(len(xy)):
            self._at(None, t)
            colour = OCCLUDED_RGB if occluded[t] else QUERY_RGB
            self.stream.log(PICKED, self.rr.Points2D(xy[t:t + 1] * s, colors=[colour],
                                                     radii=5.0))
            self.stream.log(f"{PICKED_DEPTH}/point", self.rr.Scalars(float(depth[t])))
            self.stream.log(f"{PICKED_DEPTH}/surface", self.rr.Scalars(float(surface[t])))

    def truth(self, tracks: np.ndarray, occluded: np.ndarray, size: tuple[int, int]) -> None:
        """Ground-truth (Q, T, 2) working-pixel tracks beside the final ones (cyan, where
        visible), on the frame timeline."""
        keep = evenly_spaced(len(tracks), self.cfg.final_tracks)
        tracks, occluded = tracks[keep], occluded[keep]
        s = _scale(size, self.cfg.max_side)
        for t in range(tracks.shape[1]):
            self._at(None, t)
            xy = tracks[~occluded[:, t], t] * s
            self.stream.log(TRUTH, self.rr.Points2D(xy, colors=TRUTH_RGB, radii=2.5))

    # ---- preparation -----------------------------------------------------------------
