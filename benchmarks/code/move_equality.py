"""What must not change when code only moves (issue 33): prints two hashes to compare
between the tree before a move and the tree after it.

    PYTHONPATH=TREE python -P benchmarks/code/move_equality.py [SCENE ...]

1. every preset's settings text (with ranges), its fingerprints (whole, prep, camera,
   train), each ablation's fingerprint and ``with_iterations(600)``'s text;
2. an 80-step ``tiny`` fit of a small synthetic video through ``ompp.track``: its tracks,
   occlusion and confidence, and its recording's entities and row counts (timelines
   sorted: Python prints a set in another order in each process);
3. for each prepared real SCENE given, a 60-step ``cpu`` fit: its steps' numbers and its
   parameters (about a minute a scene).
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from pathlib import Path

import numpy as np


def settings_hash() -> str:
    import ompp.config as c
    out = []
    for name in sorted(c.PRESETS):
        cfg = c.preset(name)
        out.append(cfg.as_text(ranges=True))
        out.append(" ".join([cfg.fingerprint()] + [cfg.fingerprint(p) for p in
                                                    ("prep", "camera", "train")]))
        out += [c.with_ablation(cfg, ab).fingerprint() for ab in c.ABLATIONS]
        out.append(c.with_iterations(cfg, 600).as_text())
    return hashlib.sha1("\n".join(out).encode()).hexdigest()


def fit_hashes() -> tuple[str, str]:
    import ompp
    from data_prep.synthetic import SyntheticSpec, make_video
    from ompp.config import preset, with_fields
    from ompp.viz.recording import recording_summary
    v = make_video(SyntheticSpec(width=96, height=72, n_frames=10, n_tracks=40, seed=3))
    d = Path(tempfile.mkdtemp())
    q = np.array([[0, 20, 20], [3, 50, 30], [5, 70, 40]], float)
    cfg = with_fields(preset("tiny"), {"train.iterations": 80})
    out = ompp.track(v.frames, q, config=cfg, work=d / "w", progress=False, rrd=d / "r.rrd")
    tracks = hashlib.sha1(out.tracks.tobytes() + out.occluded.tobytes()
                          + out.confidence.tobytes()).hexdigest()
    summary = {k: {f: sorted(x) if isinstance(x, set) else x for f, x in v.items()}
               for k, v in recording_summary(d / "r.rrd").items()}
    rec = hashlib.sha1(json.dumps(summary, sort_keys=True, default=str).encode()).hexdigest()
    return tracks, rec


def real_fit_hash(scene_dir: str, steps: int = 60) -> str:
    """A ``steps``-step ``cpu`` fit (schedules scaled, so the long-term outlier test runs
    from step ``steps`` x 0.4) of a prepared real scene: every step's losses and gradient
    norms, and the fitted parameters."""
    import torch

    from data_prep.scene import Scene
    from ompp.common.options import RunOptions
    from ompp.config import preset, with_iterations
    from ompp.fit.training import fit
    torch.set_num_threads(1)
    res = fit(Scene(scene_dir), with_iterations(preset("cpu"), steps), None,
              RunOptions(log=lambda m: None))
    h = hashlib.sha1(json.dumps([r.as_row() for r in res.history], sort_keys=True).encode())
    for name, p in sorted(res.model.state_dict().items()):
        h.update(name.encode() + p.detach().cpu().numpy().tobytes())
    return h.hexdigest()


if __name__ == "__main__":
    import sys

    import ompp
    print("code:", Path(ompp.__file__).parent)
    print("settings:", settings_hash())
    tracks, rec = fit_hashes()
    print("tracks:", tracks)
    print("recording:", rec)
    for scene in sys.argv[1:]:      # prepared scenes of real clips (``ompp eval --work``)
        print(f"real fit {Path(scene).parent.name}:", real_fit_hash(scene))
