"""What the chained-flow supervision costs a fitting step: seconds per step of the ``cpu``
preset with and without it, measured alternately in blocks in this one process on one
thread (the ratio is the figure; this machine is shared, so absolute times vary).

    python benchmarks/speed/chain_supervision_cost.py [--clip blackswan] [--blocks 6] [--steps 10]
        [--work /tmp/ompp-chain-cost] [--data DIR]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch


def main() -> None:
    from data_prep.prepare import prepare_scene
    from ompp.config import cpu
    from ompp.evaluation.datasets import data_root, load_annotated
    from ompp.model.tracker import TrackerModel
    from ompp.fit.sampler import CorrespondenceSampler
    from ompp.fit.supervision import chain_supervision
    from ompp.fit.objective import loss_terms
    from ompp.fit.optimiser import build_optimiser

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--clip", default="blackswan")
    p.add_argument("--blocks", type=int, default=6)
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--work", default="/tmp/ompp-chain-cost")
    p.add_argument("--data", default=None)
    a = p.parse_args()
    torch.set_num_threads(1)
    cfg = cpu()
    root = Path(a.data) if a.data else data_root() / "tapvid_davis_32f"
    video = load_annotated(root / a.clip)
    scene = prepare_scene(video.frames_dir, Path(a.work) / a.clip, cfg.prep, log=lambda m: None,
                          fov_deg=cfg.camera.fov_deg)
    t0 = time.perf_counter()
    chained = chain_supervision(scene, cfg.train.chain_grid_px, cfg.train.chain_every)
    chain_s = time.perf_counter() - t0
    runs = {}
    for name, sup in (("without", None), ("with", chained)):
        model = TrackerModel(torch.from_numpy(scene.depth()), cfg, seed=1)
        opt, _ = build_optimiser(model, cfg)
        runs[name] = (model, opt, CorrespondenceSampler(scene, cfg.train, seed=1,
                                                        supervision=sup))
    times: dict[str, list[float]] = {k: [] for k in runs}
    points: dict[str, int] = {}
    step = 200                            # past the curriculum's growth: the whole clip
    for _ in range(a.blocks):
        for name, (model, opt, sampler) in runs.items():
            t = time.perf_counter()
            for _ in range(a.steps):
                batch = sampler.sample(step)
                terms = loss_terms(model, batch, cfg.loss, step)
                opt.zero_grad(set_to_none=True)
                terms.total.backward()
                opt.step()
            times[name].append((time.perf_counter() - t) / a.steps)
            points[name] = len(batch)
        step += a.steps
    print(f"{a.clip}: {len(chained.xy)} chained tracks made in {chain_s:.2f} s")
    for name in runs:
        print(f"  {name:8} supervision: {np.median(times[name]):.3f} s/step (median of "
              f"{a.blocks} blocks of {a.steps}), {points[name]} correspondences per step")
    print(f"  ratio with/without: {np.median(times['with']) / np.median(times['without']):.2f}")


if __name__ == "__main__":
    main()
