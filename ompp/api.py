"""The Python entry point: ``ompp.track(video, queries)`` -> ``Tracks``, as the command line's
``ompp track`` does it, for use in scripts and notebooks.

    import ompp
    out = ompp.track("clip.mp4", grid_size=10)           # a 10 x 10 grid on frame 0
    out = ompp.track(frames, [[0, 120.0, 64.0]])         # (T, H, W, 3) uint8, (t, x, y)
    out.tracks, out.occluded, out.queries                # (Q, T, 2), (Q, T), (Q, 3)
"""

from __future__ import annotations

import contextlib
import tempfile
from pathlib import Path
from typing import Callable

from data_prep.video import as_video
from ompp.common.checks import real_array, whole_number
from ompp.common.errors import OmppInputError
from ompp.tracking.tracks import Tracks

__all__ = ["track", "Tracks", "as_video"]


def _queries(queries, grid_size, grid_frame, dense_frame, dense_stride, size_of):
    from ompp.run.pipeline import DenseQueries
    from ompp.tracking.queries import square_grid
    given = [queries is not None, grid_size is not None, dense_frame is not None]
    if sum(given) != 1:
        raise OmppInputError("track: expected exactly one of queries, grid_size or "
                             f"dense_frame, found {sum(given)}")
    if dense_frame is not None:
        return DenseQueries(whole_number(dense_frame, "dense_frame", 0),
                            whole_number(dense_stride, "dense_stride", 1))
    if grid_size is not None:
        _, w, h = size_of()
        return square_grid(grid_size, w, h, grid_frame)
    if isinstance(queries, (str, Path)):
        from ompp.tracking.queries import load_queries
        queries = load_queries(queries)   # the file a command line takes, checked as there
    if type(queries).__module__.startswith("torch"):
        queries = queries.detach().cpu().numpy()
    q = real_array(queries, "queries: rows (t, x, y)")
    if q.ndim == 1 and q.size == 3:
        q = q[None]
    if q.ndim == 3 and q.shape[0] == 1:   # CoTracker's batch of one, (1, Q, 3)
        q = q[0]
    if q.ndim != 2 or q.shape[1] != 3:
        raise OmppInputError(f"queries: expected rows (t, x, y) of shape (Q, 3) or (1, Q, 3), "
                             f"found {q.shape}")
    return q


def track(video, queries=None, *, grid_size: int | None = None, grid_frame: int = 0,
          dense_frame: int | None = None, dense_stride: int = 1, preset: str = "cpu",
          config=None, work: str | Path | None = None, device: str = "auto",
          seed: int | None = None, progress: bool = True, rrd: str | Path | None = None,
          supervise: "Tracks | str | Path | None" = None,
          log: Callable[[str], None] | None = None, strategies=()) -> Tracks:
    """Fit the tracker to ``video`` and track points through every frame.

    video: a (T, H, W, 3) uint8 array, a torch tensor (see ``as_video``), a video file or a
        folder of frames.
    queries: (Q, 3) rows (t, x, y), t the zero-based frame, x, y input pixels (or the path
        of a .npy, .txt or .csv file of them, as ``ompp track --queries``); or instead
        ``grid_size=N`` (N x N points on frame ``grid_frame``, CoTracker's layout) or
        ``dense_frame=F`` (every ``dense_stride``-th pixel of frame F).
    preset / config: a named preset ("cpu", "paper", "tiny") or a ``TrackerConfig``.
    work: the folder of cached inputs and checkpoints; a rerun with the same folder reuses
        them (None: a temporary folder, removed afterwards).
    device: "auto", "cpu" or "cuda[:k]". seed: overrides the config's.
    progress: log each stage and the fit's progress (to ``log``, default print).
    rrd: also write a Rerun recording there.
    supervise: tracks of this video from another tracker (a ``Tracks`` or the ``.npz`` of
        one), fitted as extra correspondences (the paper's appendix C).
    strategies: ``ompp.fit.strategies`` objects, changes to the fit no preset makes
        (``HardExampleWeights``, ``FarFlowOutliers``, ``ClipDeformGradient``).
    """
    from data_prep.video import probe_video
    from ompp.config import TrackerConfig, occlusion_fallback, with_seed
    from ompp.config import preset as named
    from ompp.common.device import resolve_device
    from ompp.common.options import RunOptions
    from ompp.run.pipeline import DenseQueries, run_tracker
    from ompp.common.progress import progress_mode
    from ompp.viz.recording import Recorder, recording_name
    cfg = config if config is not None else named(preset)
    if not isinstance(cfg, TrackerConfig):
        raise OmppInputError(f"config: expected an ompp.config.TrackerConfig, found "
                             f"{type(cfg).__name__}")
    cfg = with_seed(cfg, seed)
    say = (log or print) if progress else (lambda m: None)
    if config is None:
        # a named preset as the command line builds it; a config given runs as it is
        cfg, note = occlusion_fallback(cfg)
        if note:
            say(note)
    if supervise is not None and not isinstance(supervise, Tracks):
        supervise = Tracks.load(supervise)
    source = as_video(video)
    q = _queries(queries, grid_size, grid_frame, dense_frame, dense_stride,
                 lambda: probe_video(source))
    dev = resolve_device(device)
    recorder = None
    if rrd:
        recorder = Recorder.to_file(rrd, cfg.log)
        recorder.identify(recording_name(source, cfg), cfg)
    with contextlib.ExitStack() as stack:
        if not progress:
            stack.enter_context(progress_mode("off"))
        folder = Path(work) if work is not None else Path(
            stack.enter_context(tempfile.TemporaryDirectory(prefix="ompp-")))
        res = run_tracker(source, q, cfg, folder / "run" if work is None else folder,
                          RunOptions(device=dev, log=say, recorder=recorder,
                                     supervise=supervise, strategies=strategies))
    gs = None
    if isinstance(q, DenseQueries):
        gs = q.grid_shape(*res.scene.input_size)
    return Tracks(res.tracks, res.occluded, res.queries, gs, res.confidence)
