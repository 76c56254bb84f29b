"""The ladder's exact-input rung: the fit on a synthetic fast-motion video, with the inputs it
prepares itself (DIS flows, the motion depth prior, SIFT matches) and with the generator's
exact inputs (true flows and their visibility as the cycle check, true layer depth, true
matches), against the chain of the same DIS flows. What the fit scores on exact inputs is
the method's ceiling here; the gap between the two fits is what the inputs cost.

    python benchmarks/accuracy/exact_inputs.py [--work DIR] [--preset cpu] [--iterations N]
                                      [--fast-speed PX] [--set FIELD=VALUE ...]

It also counts, on the fast object, the correspondences per consecutive frame pair that DIS
and its cycle check keep against the true ones, and its share of the pools and of the
batches drawn in a fit (``--batches``), where a minority motion can drown.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np

from data_prep.correspondences import draw_pool
from data_prep.matches import Matches
from data_prep.scene import Scene
from data_prep.scene_files import (COUNTS, DEPTH, MATCHES, POOL_INDEX, POOLS, DirectFlow,
                                   pair_file, save_atomic, save_consecutive, save_json_atomic)
from data_prep.synthetic import (SyntheticSpec, exact_depth, exact_flow, layers_of, make_video,
                                 top_layer)
from ompp.config import preset, with_fields, with_iterations
from ompp.evaluation.against_chain import format_comparison
from ompp.common.options import RunOptions
from ompp.evaluation.evaluate import evaluate_video
from ompp.evaluation.options import EvalOptions
from ompp.fit.sampler import CorrespondenceSampler

MATCHES_PER_PAIR = 200
"""True long-term matches drawn per pair of the prepared scene's match pairs."""


EXACT_PARTS = ("flow", "depth", "matches")


def exact_scene(prepared: Path, out: Path, spec: SyntheticSpec, pool_points: int | None,
                seed: int = 0, parts: tuple[str, ...] = EXACT_PARTS) -> Path:
    """A copy of the ``prepared`` scene folder whose flows (with pools and counts), depth
    and matches, those named in ``parts``, are the generator's exact ones, for the same
    frame pairs."""
    if Scene(prepared).size != (spec.width, spec.height):
        raise SystemExit(f"the prepared scene is {Scene(prepared).size}, the video "
                         f"{(spec.width, spec.height)}: exact inputs need the video at its own "
                         "size (--set prep.video.max_side=256)")
    if out.exists():
        shutil.rmtree(out)
    shutil.copytree(prepared, out)
    layers = layers_of(spec)
    n = spec.n_frames
    counts = np.zeros((n, spec.height, spec.width), np.uint8)
    index = json.loads((out / POOL_INDEX).read_text())
    for name in index if "flow" in parts else ():
        i, j = int(name[:5]), int(name[6:])
        flow, vis = exact_flow(spec, i, j, layers)
        if abs(i - j) == 1:
            save_consecutive(out, i, j, DirectFlow(flow, vis, None))
        pool = draw_pool(vis, None, flow, pool_points, np.random.default_rng([seed, i, j]))
        save_atomic(pair_file(out / POOLS, i, j, ".npy"), pool.rows)
        index[name] = [len(pool), pool.n_consistent, int(vis.sum())]
        counts[i] += vis
    if "flow" in parts:
        save_json_atomic(out / POOL_INDEX, index)
        save_atomic(out / COUNTS, counts)
    if "depth" in parts:
        save_atomic(out / DEPTH, exact_depth(spec, layers).astype(np.float16))
    if "matches" not in parts:
        return out
    rng = np.random.default_rng(seed)
    pairs, per_pair, scores = [], [], []
    for i, j in Scene(prepared).matches().pairs:
        flow, vis = exact_flow(spec, int(i), int(j), layers)
        ys, xs = np.nonzero(vis)
        pick = rng.choice(len(xs), min(MATCHES_PER_PAIR, len(xs)), replace=False)
        src = np.stack([xs[pick], ys[pick]], 1).astype(np.float32)
        per_pair.append(np.concatenate([src, src + flow[ys[pick], xs[pick]]], 1))
        scores.append(np.ones(len(pick), np.float32))
        pairs.append((int(i), int(j)))
    Matches.from_lists(pairs, per_pair, scores).save(out / MATCHES)
    return out


def fast_object_counts(scene: Scene, spec: SyntheticSpec, cfg, batches: int) -> dict:
    """On the fast object (the top layer): its pixels per consecutive pair, how many DIS's
    cycle check keeps against how many are truly visible in the next frame, its share of
    the pools' rows and of the flow points of ``batches`` batches drawn as a fit draws
    them."""
    layers = layers_of(spec)
    fast = len(layers) - 1
    ys, xs = np.mgrid[0:spec.height, 0:spec.width]
    p = np.stack([xs, ys], -1).astype(np.float64)
    on, kept, true_kept, pool_rows, pool_fast = [], [], [], 0, 0
    for i in range(spec.n_frames - 1):
        obj = top_layer(layers, p, i) == fast
        _, vis = exact_flow(spec, i, i + 1, layers)
        on.append(int(obj.sum()))
        kept.append(int((obj & scene.mask(i, i + 1)).sum()))
        true_kept.append(int((obj & vis).sum()))
    for i, j in scene.flow_pairs():
        rows = np.asarray(scene.pool(i, j).rows)
        top = top_layer(layers, rows[:, :2].astype(np.float64), i)
        pool_rows += len(rows)
        pool_fast += int((top == fast).sum())
    sampler = CorrespondenceSampler(scene, cfg.train, seed=cfg.train.seed)
    drawn = drawn_fast = 0
    for step in range(batches):
        b = sampler.sample(step * max(1, cfg.train.iterations // max(batches, 1)))
        f = b.flow.numpy()
        xy, t = b.xy_src.numpy()[f].astype(np.float64), b.t_src.numpy()[f]
        for frame in np.unique(t):
            sel = t == frame
            drawn_fast += int((top_layer(layers, xy[sel], int(frame)) == fast).sum())
        drawn += int(f.sum())
    return dict(fast_pixels_per_frame=float(np.mean(on)),
                kept_by_dis_check=float(np.sum(kept) / max(np.sum(on), 1)),
                truly_visible_next=float(np.sum(true_kept) / max(np.sum(on), 1)),
                share_of_frame=float(np.mean(on) / (spec.width * spec.height)),
                share_of_pools=pool_fast / max(pool_rows, 1),
                share_of_batches=drawn_fast / max(drawn, 1))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, default=Path("exact-inputs-work"))
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--fast-speed", type=float, default=12.0,
                    help="pixels per frame of the fast object (192-row frames)")
    ap.add_argument("--frames", type=int, default=32)
    ap.add_argument("--batches", type=int, default=40)
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE")
    ap.add_argument("--variants", default="dis,exact",
                    help="inputs to fit: dis (its own), exact (all exact), exact-flow, "
                    "exact-depth, exact-matches (one part exact, the rest its own)")
    ap.add_argument("--out", type=Path, default=None, help="JSON of every figure")
    a = ap.parse_args(argv)
    cfg = preset(a.preset)
    if a.iterations:
        cfg = with_iterations(cfg, a.iterations)
    if a.set:
        cfg = with_fields(cfg, {k: json.loads(v) if v[:1] in "[{0123456789-tf" else v
                                for k, v in (s.split("=", 1) for s in a.set)})
    spec = SyntheticSpec(n_frames=a.frames, fast_speed=a.fast_speed, n_tracks=400)
    folder = make_video(spec).save(a.work / "video" / "synthetic")
    results, detail = {}, {}
    variants = a.variants.split(",")
    if variants[0] != "dis":
        variants = ["dis"] + variants       # the others are made from its scene
    for name in variants:
        scene_dir = a.work / f"scene-{name}"
        if name != "dis":
            parts = EXACT_PARTS if name == "exact" else (name.split("-", 1)[1],)
            exact_scene(a.work / "scene-dis", scene_dir, spec, cfg.prep.flow.pool_points,
                        parts=parts)
        rows = evaluate_video(folder, cfg, "strided", a.work / f"fit-{name}", EvalOptions(
            run=RunOptions(log=lambda m: None, scene_dir=scene_dir)))
        results[f"ompp ({name} inputs)"] = rows["ompp"]
        results["chained DIS flow"] = rows["chained-flow"]
        detail[name] = rows["ompp"].detail
        counts = fast_object_counts(Scene(scene_dir), spec, cfg, a.batches)
        detail[name + "/fast_object"] = counts
    print(f"synthetic {spec.n_frames} frames {spec.width}x{spec.height}, fast object "
          f"{spec.fast_speed:g} px/frame; preset {cfg.name}, {cfg.train.iterations} steps")
    for k, r in results.items():
        print(f"  {k:<22} AJ {r.AJ:6.2f}  delta_avg {r.delta_avg:6.2f}  OA {r.OA:6.2f}")
    for name in variants:
        c = detail[name + "/fast_object"]
        print(f"  fast object, {name} inputs: {c['fast_pixels_per_frame']:.0f} px per frame "
              f"({100 * c['share_of_frame']:.1f}% of it); kept by the check "
              f"{100 * c['kept_by_dis_check']:.1f}% (truly visible next frame "
              f"{100 * c['truly_visible_next']:.1f}%); {100 * c['share_of_pools']:.2f}% of the "
              f"pools, {100 * c['share_of_batches']:.2f}% of the batches' flow points")
    print(format_comparison({f"{k} inputs": detail[k] for k in variants}))
    if a.out:
        a.out.write_text(json.dumps(dict(results={k: v.as_dict() for k, v in results.items()},
                                         fast_object={k: detail[k + "/fast_object"]
                                                      for k in variants}), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
