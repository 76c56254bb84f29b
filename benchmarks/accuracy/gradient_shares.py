"""The ladder's last rung: on the synthetic fast-motion video, each loss term's share of the
gradient, and the fast object's share of each term's gradient, read from a fitted model of
``benchmarks/accuracy/exact_inputs.py``'s work folder (no second fit).

    python benchmarks/accuracy/gradient_shares.py WORK [--variant dis] [--preset cpu]
                                          [--iterations N] [--batches 20]

For batches drawn as the fit draws them in its last steps, the correspondences
are split by what their source pixel shows (the fast object, the rest) and by kind (flow,
long-term). The gradient of each loss term (pixel, depth, depth prior, depth gradient,
outlier), weighted as in the total, is taken over every optimised parameter (the
deformation's network and grids, the depth maps) for each part alone, scaled by the
part's share of the batch's weight (so that the parts' gradients sum to about the batch's
own: the outlier rule and the medians are taken within each part). It prints the norm of
each (mean over the batches), the fast object's share of each term, and each term's share
of what the fast object receives.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
import torch

from data_prep.scene import Scene
from data_prep.synthetic import SyntheticSpec, layers_of, top_layer
from ompp.config import preset, with_iterations
from ompp.fit.losses import longterm_weight
from ompp.fit.objective import loss_terms
from ompp.fit.sampler import Batch, CorrespondenceSampler
from ompp.model.tracker import TrackerModel

TERMS = ("pixel", "depth", "depth_prior", "depth_grad", "outlier")


def subset(b: Batch, keep: torch.Tensor) -> Batch:
    """The rows ``keep`` (N,) bool of a batch."""
    return Batch(*(None if getattr(b, f) is None else getattr(b, f)[keep]
                   for f in Batch.TENSORS))


def term_gradients(model, b: Batch, cfg, step: int) -> dict[str, float]:
    """{term: |d (w_term * term) / d parameters|} of one (sub-)batch, over every optimised
    parameter (the deformation's and the depth maps')."""
    params = [p for p in model.parameters() if p.requires_grad]
    lc = cfg.loss
    weight = dict(pixel=lc.w_pixel, depth=lc.w_depth, depth_prior=lc.w_depth_prior,
                  depth_grad=lc.w_depth_grad, outlier=lc.w_outlier)
    terms = loss_terms(model, b, lc, step)   # one forward pass, a backward pass per term
    out = {}
    for name in TERMS:
        v = getattr(terms, name)
        if v is None or not v.requires_grad or weight[name] == 0:
            out[name] = 0.0
            continue
        g = torch.autograd.grad(weight[name] * v, params, allow_unused=True, retain_graph=True)
        out[name] = float(sum(float((x * x).sum()) for x in g if x is not None) ** 0.5)
    return out


def shares(work: Path, variant: str, cfg, batches: int, spec: SyntheticSpec) -> dict:
    scene = Scene(work / f"scene-{variant}")
    state = torch.load(work / f"fit-{variant}" / "fit" / "checkpoint.pt", map_location="cpu",
                       weights_only=False)
    model = TrackerModel(torch.from_numpy(scene.depth()), cfg, seed=cfg.train.seed)
    model.load_state_dict(state["model"])
    layers = layers_of(spec)
    fast = len(layers) - 1
    sampler = CorrespondenceSampler(scene, cfg.train, seed=cfg.train.seed + 1)
    n = cfg.train.iterations
    acc: dict[str, list[float]] = {}
    for step in range(n - batches, n):
        b = sampler.sample(step)
        xy, t = b.xy_src.numpy().astype(np.float64), b.t_src.numpy()
        on = np.zeros(len(b), bool)
        for frame in np.unique(t):
            sel = t == frame
            on[sel] = top_layer(layers, xy[sel], int(frame)) == fast
        on = torch.from_numpy(on)
        total = float(b.weight.sum())
        for obj_name, obj in (("fast", on), ("rest", ~on)):
            for kind, k in (("flow", b.flow), ("longterm", b.longterm)):
                keep = obj & k
                if int(keep.sum()) < 2:
                    continue
                part = subset(b, keep)
                # a part's mean times its share of the batch's weight: its part of the
                # batch's mean (the long-term part scaled by its schedule weight)
                scale = float(part.weight.sum()) / total
                if kind == "longterm":
                    scale *= longterm_weight(step, cfg.loss)
                    part = dataclasses.replace(part, longterm=torch.zeros_like(part.longterm))
                for term, v in term_gradients(model, part, cfg, step).items():
                    acc.setdefault(f"{obj_name}/{kind}/{term}", []).append(scale * v)
                acc.setdefault(f"{obj_name}/{kind}/points", []).append(int(keep.sum()))
    return {k: float(np.mean(v)) for k, v in acc.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("work", type=Path)
    ap.add_argument("--variant", default="dis")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--batches", type=int, default=20)
    ap.add_argument("--fast-speed", type=float, default=12.0)
    ap.add_argument("--frames", type=int, default=32)
    ap.add_argument("--out", type=Path)
    a = ap.parse_args(argv)
    cfg = preset(a.preset)
    if a.iterations:
        cfg = with_iterations(cfg, a.iterations)
    spec = SyntheticSpec(n_frames=a.frames, fast_speed=a.fast_speed, n_tracks=400)
    got = {}
    for variant in a.variant.split(","):
        got[variant] = rows = shares(a.work, variant, cfg, a.batches, spec)
        print(f"{variant} inputs, the last {a.batches} steps' batches "
              f"({cfg.train.iterations} steps): gradient norm per term, scaled to its part")
        print(f"  {'part':<16}{'points':>8}" + "".join(f"{t:>12}" for t in TERMS))
        for obj in ("fast", "rest"):
            for kind in ("flow", "longterm"):
                key = f"{obj}/{kind}"
                if key + "/points" not in rows:
                    continue
                print(f"  {key:<16}{rows[key + '/points']:>8.0f}"
                      + "".join(f"{rows[f'{key}/{t}']:>12.4f}" for t in TERMS))
        for kind in ("flow", "longterm"):
            f = [rows.get(f"fast/{kind}/{t}", 0.0) for t in TERMS]
            r = [rows.get(f"rest/{kind}/{t}", 0.0) for t in TERMS]
            share = " ".join(f"{t} {100 * a_ / max(a_ + b_, 1e-12):.1f}%"
                             for t, a_, b_ in zip(TERMS, f, r))
            own = " ".join(f"{t} {100 * a_ / max(sum(f), 1e-12):.1f}%" for t, a_ in zip(TERMS, f))
            print(f"  {kind}: the fast object's share of each term: {share}")
            print(f"  {kind}: each term's share of the fast object's gradient: {own}")
    if a.out:
        a.out.write_text(json.dumps(got, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
