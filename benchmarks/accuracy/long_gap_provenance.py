"""Where the wrong long-gap training correspondences come from, and what a check against
the chain of consecutive flows could remove (issue 40, rung 2), without a second prep.

For every pair (i, j) of a prepared scene, each pool row near
an annotated point (as ``pool_error_on_truth.py`` picks them) is put in one of three
classes by the chain of consecutive flows from its source pixel, walked as the prep walks
it (its cycle masks, the frame and the colour check; a chain ends at its first failed
link):

- ``agree``: the chain is alive at frame j and lands within ``--agree`` px of the row
  (the rows the chain filled in are here, at 0 px);
- ``disagree``: alive, and more than ``--agree`` px away;
- ``dead``: the chain failed before j, so the two cannot be compared.

It prints the share of rows in each class and each class's wrong share (more than
``BAD_PX`` at 480 rows from the annotated motion), then the per-point wrong share (the
median row near a point, as ``pool_error_on_truth.py`` scores it) and the rows kept under
the rules a chain check can make:

- ``today``: every row;
- ``drop``: disagreeing rows dropped;
- ``replace``: disagreeing rows take the chain's answer;
- ``confirmed``: only rows the chain confirms (dead ones dropped too);
- ``today+ncc T`` / ``confirmed+ncc T``: those rows whose colour patch around the source
  and around the target (``NCC_RADIUS`` px at 480 rows) correlate at least T (``--ncc``):
  a test that does not share the flows' errors, as the chain does.

The rows kept are counted over a sample of every pool (``KEEP_SAMPLE`` rows a pair), not
only near the points.

    python benchmarks/accuracy/long_gap_provenance.py EVAL_WORK [--videos a,b] [--agree 4]

EVAL_WORK is an ``ompp eval`` work folder (VIDEO/scene); the chain's settings are the
``cpu`` preset's (``--preset``), which must be the ones the scenes were prepared with.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from data_prep.flow import colour_consistent, pixel_grid
from data_prep.flow_walk import chain_step
from data_prep.patch_check import point_patch_ncc
from data_prep.scene import Scene
from ompp.common.units import REFERENCE_HEIGHT
from ompp.config import preset
from ompp.evaluation.datasets import data_root, load_annotated

BAD_PX = 8.0
"""A correspondence more than this far (at 480 rows) from the annotated motion is wrong."""
CLASSES = ("agree", "disagree", "dead")
BASE_RULES = ("today", "drop", "replace", "confirmed")
NCC_RADIUS = 6.0
"""Half the side of the appearance patch, pixels at ``REFERENCE_HEIGHT`` rows."""
KEEP_SAMPLE = 2000
"""Rows of each pool sampled to count the rows a rule keeps."""
BUCKETS = ((1, 1), (2, 4), (5, 8), (9, 12))
"""Gap buckets of the report (inclusive)."""


def chains_from(scene: Scene, i: int, d: int, reach: int, chain_cfg):
    """Yield (j, pos (H, W, 2), alive (H, W)) for j = i + d, i + 2d, ... up to ``reach``
    frames away: frame i's pixels chained through the consecutive flows, ended at the first
    failed link, a step off the frame or a failed colour check (``prep.chain``)."""
    frames = scene.frames()
    n = scene.n_frames
    w, h = scene.size
    grid = pixel_grid(h, w)
    src = np.asarray(frames[i])
    pos, ok = grid.copy(), np.ones((h, w), bool)
    for k in range(1, reach + 1):
        j = i + d * k
        if not 0 <= j < n:
            return
        pos, ok = chain_step(pos, ok, scene.flow(j - d, j), scene.mask(j - d, j))
        ok &= colour_consistent(src, np.asarray(frames[j]), pos, chain_cfg.rgb_threshold,
                                chain_cfg.rgb_metric)
        yield j, pos, ok


def provenance(scene: Scene, points: np.ndarray, occluded: np.ndarray, radius: float,
               agree_px: float, chain_cfg, ncc: tuple[float, ...] = ()) -> dict:
    """Per gap: row counts and wrong rows per class, and per rule the points' median-row
    errors and the rows kept. ``points`` (N, T, 2) working pixels, ``occluded`` (N, T)."""
    h = scene.size[1]
    to480 = REFERENCE_HEIGHT / h
    agree_work = agree_px / to480
    patch = max(1, int(round(NCC_RADIUS / to480)))
    frames = scene.frames()
    rules = rule_names(ncc)
    rng = np.random.default_rng(0)
    pairs = set(scene.flow_pairs())
    reach = max(abs(j - i) for i, j in pairs)
    out: dict[int, dict] = {}
    for i in range(scene.n_frames):
        for d in (-1, 1):
            for j, pos, ok in chains_from(scene, i, d, reach, chain_cfg):
                gap = abs(j - i)
                if (i, j) not in pairs:
                    continue
                e = out.setdefault(gap, dict(
                    rows={c: 0 for c in CLASSES}, wrong={c: 0 for c in CLASSES},
                    all_rows={c: 0 for c in CLASSES}, kept={r: 0 for r in rules},
                    sampled=0, point_err={r: [] for r in rules}))
                pool = scene.pool(i, j)
                src, flow = pool.xy(), pool.flow()
                xi = np.clip(np.rint(src[:, 0]).astype(int), 0, pos.shape[1] - 1)
                yi = np.clip(np.rint(src[:, 1]).astype(int), 0, pos.shape[0] - 1)
                chain_flow = pos[yi, xi] - src
                alive = ok[yi, xi]
                apart = np.linalg.norm(chain_flow - flow, axis=1) > agree_work
                cls = np.where(~alive, 2, np.where(apart, 1, 0))
                for c, name in enumerate(CLASSES):
                    e["all_rows"][name] += int((cls == c).sum())
                fi, fj = np.asarray(frames[i]), np.asarray(frames[j])
                some = rng.choice(len(src), size=min(KEEP_SAMPLE, len(src)), replace=False)
                for rule, keep in rule_masks(cls[some], point_patch_ncc(
                        fi, fj, src[some], src[some] + flow[some], patch), ncc).items():
                    e["kept"][rule] += int(keep.sum())
                e["sampled"] += len(some)
                both = ~occluded[:, i] & ~occluded[:, j]
                for p_i, p_j in zip(points[both, i], points[both, j]):
                    near = np.flatnonzero(np.abs(src - p_i).max(1) <= radius)
                    err = np.linalg.norm(p_i + flow[near] - p_j, axis=1) * to480
                    err_chain = np.linalg.norm(p_i + chain_flow[near] - p_j, axis=1) * to480
                    c = cls[near]
                    for k, name in enumerate(CLASSES):
                        e["rows"][name] += int((c == k).sum())
                        e["wrong"][name] += int(((c == k) & (err > BAD_PX)).sum())
                    nc = point_patch_ncc(fi, fj, src[near], src[near] + flow[near], patch)
                    for rule, keep in rule_masks(c, nc, ncc).items():
                        v = np.where(c == 1, err_chain, err)[keep] if rule == "replace" \
                            else err[keep]
                        e["point_err"][rule].append(float(np.median(v)) if len(v) else np.nan)
    return out


def rule_names(ncc: tuple[float, ...]) -> list[str]:
    return list(BASE_RULES) + [f"{r}+ncc {t:g}" for t in ncc for r in ("today", "confirmed")]


def rule_masks(cls: np.ndarray, ncc_rows: np.ndarray, ncc: tuple[float, ...]
               ) -> dict[str, np.ndarray]:
    """The (N,) rows each rule keeps, from their class (0 agree, 1 disagree, 2 dead) and
    their patch NCC."""
    everything = np.ones(len(cls), bool)
    out = dict(today=everything, drop=cls != 1, replace=everything, confirmed=cls == 0)
    for t in ncc:
        out[f"today+ncc {t:g}"] = ncc_rows >= t
        out[f"confirmed+ncc {t:g}"] = (cls == 0) & (ncc_rows >= t)
    return out


def summarise(res: dict) -> dict:
    """Per gap bucket: class shares and wrong shares of the rows near points, and per rule
    the per-point wrong share, coverage and the share of rows kept."""
    out = {}
    for lo, hi in BUCKETS:
        es = [res[g] for g in range(lo, hi + 1) if g in res]
        if not es:
            continue
        rows = {c: sum(e["rows"][c] for e in es) for c in CLASSES}
        wrong = {c: sum(e["wrong"][c] for e in es) for c in CLASSES}
        total = max(sum(rows.values()), 1)
        sampled = max(sum(e["sampled"] for e in es), 1)
        keep = {r: sum(e["kept"][r] for e in es) / sampled for r in es[0]["kept"]}
        rules = {}
        for r in es[0]["kept"]:
            v = np.asarray([x for e in es for x in e["point_err"][r]])
            cov = np.isfinite(v)
            rules[r] = dict(covered=float(cov.mean()) if len(v) else float("nan"),
                            wrong=float((v[cov] > BAD_PX).mean()) if cov.any() else float("nan"),
                            kept=keep[r])
        out[f"{lo}-{hi}"] = dict(
            share={c: rows[c] / total for c in CLASSES},
            wrong={c: (wrong[c] / rows[c]) if rows[c] else float("nan") for c in CLASSES},
            rows_near_points=total, rules=rules)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("work", type=Path)
    ap.add_argument("--videos", default=None)
    ap.add_argument("--data", type=Path, default=None)
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--radius", type=float, default=2.0,
                    help="working pixels between a point and a pool row's source")
    ap.add_argument("--agree", type=float, default=4.0,
                    help="px at 480 rows within which the chain confirms a row")
    ap.add_argument("--ncc", default="", help="comma-separated patch NCC thresholds")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    data = a.data or data_root() / "tapvid_davis_32f"
    chain_cfg = preset(a.preset).prep.chain
    names = a.videos.split(",") if a.videos else sorted(
        p.name for p in a.work.iterdir() if (p / "scene").is_dir())
    report = {}
    for name in names:
        scene = Scene(a.work / name / "scene")
        ann = load_annotated(data / name)
        sx, sy = scene.to_input_scale
        ncc = tuple(float(v) for v in a.ncc.split(",") if v)
        s = summarise(provenance(scene, ann.points / np.array([sx, sy]), ann.occluded,
                                 a.radius, a.agree, chain_cfg, ncc))
        report[name] = s
        print(f"{name} (agree within {a.agree:g} px at 480 rows)")
        print("  gaps   rows near points: agree / disagree / dead   their wrong share")
        for b, r in s.items():
            sh, wr = r["share"], r["wrong"]
            print(f"  {b:>5}  {100 * sh['agree']:5.1f} / {100 * sh['disagree']:5.1f} / "
                  f"{100 * sh['dead']:5.1f}%        {100 * wr['agree']:5.1f} / "
                  f"{100 * wr['disagree']:5.1f} / {100 * wr['dead']:5.1f}%")
        print("  rule: points wrong (rows kept) at gaps " + " | ".join(s))
        for k in rule_names(ncc):
            print(f"  {k:>18}: " + " | ".join(
                f"{100 * r['rules'][k]['wrong']:5.1f}% ({100 * r['rules'][k]['kept']:3.0f}%)"
                for r in s.values()))
    if a.json:
        a.json.write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
