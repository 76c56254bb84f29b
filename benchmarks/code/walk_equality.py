"""What the one flow walk (issue 43) must not change: the outputs of every walk through
consecutive flows, on prepared scenes and fitted tracks, printed as one hash per scene to
compare between the tree before the change and the tree after it.

    PYTHONPATH=TREE python -P benchmarks/code/walk_equality.py EVAL_WORK [EVAL_WORK ...]

EVAL_WORK: ``ompp eval --work`` folders (``<clip>/scene`` and ``<clip>/eval_tracks.npz``,
whose fitted tracks before refinement are walked). Per scene: the chained supervision's
grid (``chain_tracks``), the confidence's two disagreements, the refinement at the
``cpu`` preset's decay and radius, the chained-flow baseline (on the working frames),
the pools' ``chain_step`` over the first links, and the frame rule at the edges. About a
minute per 32-frame scene on one core.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

import numpy as np


def chain_step_fn():
    try:
        from data_prep.flow_walk import chain_step
    except ImportError:                      # the tree before the walk was written once
        from data_prep.flow import chain_step
    return chain_step


def edge_rule(w: int = 40, h: int = 30) -> list[np.ndarray]:
    """The frame rule's answers on points at and around every edge."""
    import torch

    from ompp.fit.losses import outside_frame
    from ompp.tracking.inference import outside
    xs = np.array([-1.0, -0.5001, -0.5, -0.4999, 0.0, 0.0001, w - 1.0001, w - 1.0, w - 0.9999,
                   w - 0.5001, w - 0.5, w - 0.4999, w + 0.0], np.float32)
    gx, gy = np.meshgrid(xs, xs * h / w)
    pts = np.stack([gx.ravel(), gy.ravel()], 1)
    t = torch.as_tensor(pts)
    return [outside(t, w, h).numpy(), outside_frame(t, w, h, 0.0).numpy(),
            outside_frame(t, w, h, 2.0).numpy()]


def scene_outputs(clip: Path) -> list[np.ndarray]:
    from data_prep.chain_tracks import chain_tracks
    from data_prep.scene import Scene
    from ompp.config import preset
    from ompp.evaluation.baseline import chain_flow
    from ompp.run.pipeline import refine_tracks, to_working
    from ompp.tracking.confidence import flow_disagreements
    scene = Scene(clip / "scene")
    saved = np.load(clip / "eval_tracks.npz")
    q_work = to_working(saved["queries"], scene)
    sx, sy = scene.to_input_scale
    tracks = (saved["fit_unrefined_tracks"] / np.array([sx, sy])).astype(np.float32)
    occ = saved["fit_occluded"]
    out = list(chain_tracks(scene, 16.0, 8))
    out += list(flow_disagreements(tracks, q_work, scene.flow, scene.mask))
    out.append(refine_tracks(tracks, occ, q_work, scene, preset("cpu").inference))
    frames = np.asarray(scene.frames())
    out += list(chain_flow(frames, q_work))
    w, h = scene.size
    ys, xs = np.mgrid[0:h:4, 0:w:4].astype(np.float32)
    pos, ok = np.stack([xs, ys], -1), np.ones(xs.shape, bool)
    step = chain_step_fn()
    for i in range(min(4, scene.n_frames - 1)):
        pos, ok = step(pos, ok, scene.flow(i, i + 1), scene.mask(i, i + 1))
        out += [pos, ok]
    return out


def digest(arrays: list[np.ndarray]) -> str:
    h = hashlib.sha1()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("work", nargs="+", type=Path)
    args = ap.parse_args(argv)
    print(f"edge rule: {digest(edge_rule())}")
    for work in args.work:
        for clip in sorted(p for p in work.iterdir() if (p / "eval_tracks.npz").is_file()):
            print(f"{clip.name}: {digest(scene_outputs(clip))}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
