"""What ``Recorder`` logs of a run's inputs: the frames, the depth prior, the long-term
matches and the flows of sample pairs, and the depth maps as they are fitted."""

from __future__ import annotations

import numpy as np
import torch

from ompp.viz.recording.entities import DEPTH_PRIOR, FLOW, MATCHES, RGB, VISIBLE_RGB
from ompp.viz.recording.images import _scale, _shrink


class InputsLog:
    """The inputs' part of ``Recorder``: frames, depth, matches, flows.

    A mixin of ``Recorder``: it logs through the recorder's ``stream``, ``rr`` and ``cfg``
    and its ``image``, ``points``, ``lines`` and ``series``."""

    def prepared(self, scene, map_scale: float, prep=None) -> None:
        """Everything preparation made: frames, depth prior (at ``map_scale``), flows, and
        long-term matches (after each filter, given the ``PrepConfig`` it was made with)."""
        self.frames(scene.frames())
        self.depth_prior(scene.depth(), map_scale)
        self.flows(scene)
        self.matches(scene, prep)

    def frames(self, frames: np.ndarray) -> None:
        """(T, H, W, 3) uint8 RGB working frames, JPEG, on the frame timeline."""
        import cv2
        rr = self.rr
        for t in range(frames.shape[0]):
            img = _shrink(np.asarray(frames[t]), self.cfg.max_side, cv2.INTER_AREA)
            # iteration 0 as well: on the iteration timeline the frame view is not empty
            self._at(iteration=0, frame=t)
            self.stream.log(RGB, rr.Image(img).compress(jpeg_quality=self.cfg.jpeg_quality))

    def depth_prior(self, prior: np.ndarray, map_scale: float) -> None:
        """(T, H, W) prior depth, brought to the optimised maps' resolution (``map_scale``
        of the frame) so the two sit side by side, on the frame timeline."""
        from ompp.model.depth_maps import downsample
        self._depth(DEPTH_PRIOR, downsample(torch.as_tensor(np.asarray(prior)).float(),
                                            map_scale), iteration=0)

    def _depth(self, path: str, depth, iteration: int | None, first_frame: int | None = 0
               ) -> None:
        """(T, h, w) depth as 16-bit millimetres of its units, at most ``depth_max_side``,
        at frames ``first_frame + t`` (None: a single map off the frame timeline)."""
        import cv2
        d = depth.detach().cpu().numpy() if isinstance(depth, torch.Tensor) else np.asarray(depth)
        for t in range(d.shape[0]):
            m = _shrink(d[t], self.cfg.depth_max_side, cv2.INTER_AREA)
            mm = np.clip(np.round(m * 1000.0), 0, 65535).astype(np.uint16)
            self._log_at(path, self.rr.DepthImage(mm, meter=1000.0), iteration=iteration,
                         frame=None if first_frame is None else first_frame + t)

    # ---- fitting ---------------------------------------------------------------------

    def matches(self, scene, prep=None, max_pairs: int = 4,
                pairs: list[tuple[int, int]] | None = None) -> None:
        """Long-term matches of frame pairs (``pairs``, else ``max_pairs`` evenly chosen
        matched pairs), drawn on their frames: one image (``prep/matches/frames``) with a row
        per pair, frame i left and frame j right, and a line between the two ends of each
        match. Green: those the fit uses (``<pair>/kept``); for a feature-map matcher
        (DINOv2, dense SIFT) given the scene's ``prep`` config, also those each filter of the
        chain removed, in that filter's colour (``<pair>/removed/<k>_<filter>``)."""
        import cv2

        from data_prep.match_filters import removals
        from data_prep.prepare import match_stages
        from ompp.viz.overlay import removed_colour
        m = scene.matches()
        if len(m.pairs) == 0 and pairs is None:
            return
        s = _scale(scene.size, self.cfg.max_side)
        index = {(int(a), int(b)): k for k, (a, b) in enumerate(m.pairs)}
        if pairs is None:
            pairs = [tuple(int(v) for v in m.pairs[k]) for k in
                     np.linspace(0, len(m.pairs) - 1, min(max_pairs, len(m.pairs))).astype(int)]
        frames = scene.frames()
        rows = [np.concatenate([_shrink(np.asarray(frames[f]), self.cfg.max_side,
                                        cv2.INTER_AREA) for f in (i, j)], axis=1)
                for i, j in pairs]
        self._log_at(f"{MATCHES}/frames", self.rr.Image(np.concatenate(rows)).compress(
            jpeg_quality=self.cfg.jpeg_quality))
        for k, (i, j) in enumerate(pairs):
            base = f"{MATCHES}/{i:03d}_{j:03d}"
            h, w2 = rows[k].shape[:2]
            shift = (w2 // 2, k * h)
            stages = match_stages(scene, prep, i, j) if prep is not None else None
            for n, name, gone in removals(stages or []):
                name = name.replace(" + ", "_").replace(" ", "_")
                self._match_lines(f"{base}/removed/{n}_{name}", gone * s, shift,
                                  removed_colour(n))
            if (i, j) in index:
                self._match_lines(f"{base}/kept", m.of_pair(index[(i, j)]) * s, shift,
                                  VISIBLE_RGB)

    def _match_lines(self, path: str, xy: np.ndarray, shift: tuple[int, int], colour) -> None:
        """(N, 4) matches (x_i, y_i, x_j, y_j) as segments from frame i to frame j, the pair's
        row of the matches image starting ``shift[1]`` down and frame j ``shift[0]`` right."""
        dx, dy = shift
        ends = np.stack([xy[:, :2] + np.array([0.0, dy]), xy[:, 2:] + np.array([dx, dy])],
                        axis=1).astype(np.float32)
        self._log_at(path, self.rr.LineStrips2D(ends, colors=colour, radii=0.6))
        self._log_at(f"{path}/ends", self.rr.Points2D(ends.reshape(-1, 2), colors=colour,
                                                     radii=1.5))

    def flows(self, scene) -> None:
        """Per frame t: the flow t -> t+1 in the colour wheel (JPEG; saturation 1 at the
        clip's largest consecutive motion) and its cycle-consistency mask."""
        import cv2

        from ompp.viz.overlay import flow_colours
        rr = self.rr
        pairs = set(scene.flow_pairs())
        steps = [t for t in range(scene.n_frames - 1) if (t, t + 1) in pairs]
        top = max([float(np.abs(np.asarray(scene.flow(t, t + 1), np.float32)).max())
                   for t in steps] + [1e-6])
        for t in steps:
            f = _shrink(np.asarray(scene.flow(t, t + 1), np.float32), self.cfg.max_side,
                        cv2.INTER_AREA)
            mask = _shrink(np.asarray(scene.mask(t, t + 1)).astype(np.uint8),
                           self.cfg.max_side, cv2.INTER_NEAREST)
            self._at(frame=t)
            self.stream.log(f"{FLOW}/colour", rr.Image(flow_colours(f, top)).compress(
                jpeg_quality=self.cfg.jpeg_quality))
            self.stream.log(f"{FLOW}/cycle_mask", rr.SegmentationImage(mask))
