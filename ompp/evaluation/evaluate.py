"""Scoring the tracker (and the chained-flow baseline) on TAP-Vid-style folders.

A dataset folder holds one folder per video with ``frames/`` and ``annotations.npz``
(``points`` (N, T, 2) x, y in frame pixels; ``occluded`` (N, T); ``height``, ``width``), the
layout of ``../shared/data/tapvid_davis_32f``, or ``badja.npz`` (joint tracks of long
videos, ``ompp.evaluation.badja``, ``../shared/data/badja_dev``). Longer videos without tracks of
their own are scored on their first frames against another folder's annotations of the
same clips (``truth``, e.g. ``davis_full`` against ``tapvid_davis_32f``).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from data_prep.video import probe_video, read_video
from ompp.common.checks import resource_count
from ompp.common.errors import OmppInputError
from ompp.config import TrackerConfig
from ompp.evaluation.against_chain import PREFIX, aj_split, chain_comparison
from ompp.evaluation.badja import (is_joint_video, joint_queries, joint_scores, joint_truth,
                                   load_joint_video)
from ompp.evaluation.baseline import chain_flow
from ompp.evaluation.datasets import load_annotated, sample_queries
from ompp.evaluation.metrics import (Truth, reappearance_mask, tapvid_metrics,
                                     temporal_coherence)
from ompp.evaluation.scores import COLUMNS, Scores
from ompp.fit.resume import fit_fingerprint
from ompp.common.options import RunOptions
from ompp.evaluation.options import EvalOptions, legacy_eval_options
from ompp.run.pipeline import run_tracker, track_input


def score(truth: Truth, tracks: np.ndarray, occ: np.ndarray, mode: str) -> Scores:
    """TAP-Vid metrics and TC of one video's tracks (Q, T, 2) and occlusion (Q, T) against
    ``truth``, plus ``AJ_reid``: AJ on the frames beyond a ground-truth occlusion
    (``reappearance_mask``; NaN where no point comes back)."""
    m = tapvid_metrics(truth, tracks, occ, mode)
    m["TC"] = temporal_coherence(truth.tracks, truth.occluded, tracks, truth.width,
                                 truth.height)
    back = reappearance_mask(truth.queries[:, 0], truth.occluded)
    m["n_reid"] = float((back & ~truth.occluded).sum())
    m["AJ_reid"] = (tapvid_metrics(truth, tracks, occ, mode, subset=back)["AJ"]
                    if m["n_reid"] else float("nan"))
    return Scores.from_dict(m)


def evaluate_joints(folder: str | Path, cfg: TrackerConfig, work_dir: str | Path,
                    options: EvalOptions | None = None, **legacy) -> dict[str, Scores]:
    """Rows {"ompp", "chained-flow"} of delta_seg and delta_avg for one BADJA-style clip
    (``ompp.evaluation.badja``); of ``options`` it reads ``baseline`` and ``run``."""
    opts = legacy_eval_options(options, legacy, "evaluate_joints", _JOINT_KEYWORDS)
    whole = load_joint_video(folder)
    video = whole.first(opts.frames)
    q, joints = joint_queries(video)
    source = first_frames(video.frames_dir, video.n_frames, whole.n_frames)
    res = run_tracker(source, q, cfg, work_dir, opts.run.but(close_recorder=True, truth=None))
    rows = {"ompp": Scores.from_dict(joint_scores(video, q, joints, res.tracks)).with_values(
        seconds=res.seconds.total)}
    fitted = unrefined_tracks(res, q, cfg)
    if fitted is not None:
        rows[UNREFINED] = Scores.from_dict(joint_scores(video, q, joints, fitted[0]))
    if opts.baseline:
        t0 = time.perf_counter()
        bt, bo = chain_flow(_frames_of(source)[:video.n_frames], q)
        rows["chained-flow"] = Scores.from_dict(joint_scores(video, q, joints, bt)).with_values(
            seconds=time.perf_counter() - t0)
        gt, hidden = joint_truth(video, q, joints)
        rows["ompp"] = rows["ompp"].with_values(**chain_comparison(
            Truth(q, gt, hidden, video.width, video.height), res.tracks, bt, bo, "strided"))
        EvalTracks(q, gt, hidden, res.tracks, res.occluded, bt, bo, res.confidence,
                   fitted[0] if fitted is not None else None).save(work_dir)
    return rows


_JOINT_KEYWORDS = ("device", "log", "baseline", "recorder", "scene_dir")
_VIDEO_KEYWORDS = _JOINT_KEYWORDS + ("occlusion_variants", "truth")
_VARIANT_KEYWORDS = ("workers", "threads", "baseline", "log", "record_dir")
"""The keywords each function took one by one before ``EvalOptions``."""

UNREFINED = "ompp/unrefined"
"""The eval row of the fit's own positions, before the flow-anchored refinement
(``ompp.tracking.refine``): what the refinement buys, on every evaluation."""


def unrefined_tracks(res, q: np.ndarray, cfg: TrackerConfig
                     ) -> tuple[np.ndarray, np.ndarray] | None:
    """(tracks, occluded) of ``res``'s fitted model without the refinement, in input pixels;
    None where the config does not refine."""
    if cfg.inference.refine_decay == 0:
        return None
    tracks, occ, _, _ = track_input(res.fit.model, res.scene, q,
                                    dataclasses.replace(cfg.inference, refine_decay=0.0))
    return tracks, occ


TRACKS_FILE = "eval_tracks.npz"
"""What an evaluation leaves in each video's work folder besides the fit: the queries, the
truth and both methods' tracks (``queries``, ``gt``, ``gt_occluded``, ``fit_tracks``,
``fit_occluded``, ``fit_confidence``, ``chain_tracks``, ``chain_occluded``, and
``fit_unrefined_tracks``, the fit's positions before the refinement, in input pixels), so
that a point-by-point study needs no second fit."""


@dataclass(frozen=True)
class EvalTracks:
    """One video's queries (Q, 3) (t, x, y), truth and both methods' tracks (Q, T, 2) x, y
    in input pixels with their occlusion (Q, T), as ``TRACKS_FILE`` keeps them (its keys
    are these fields' names; the last two are left out when None)."""

    queries: np.ndarray
    gt: np.ndarray
    gt_occluded: np.ndarray
    fit_tracks: np.ndarray
    fit_occluded: np.ndarray
    chain_tracks: np.ndarray
    chain_occluded: np.ndarray
    fit_confidence: np.ndarray | None = None
    fit_unrefined_tracks: np.ndarray | None = None

    def save(self, work_dir: str | Path) -> None:
        """Write ``work_dir/TRACKS_FILE`` (whole or not at all)."""
        from ompp.common.outputs import atomic_output
        arrays = {k: v for k, v in dataclasses.asdict(self).items() if v is not None}
        with atomic_output(Path(work_dir) / TRACKS_FILE) as tmp:
            np.savez(tmp, **arrays)


def evaluate_video(folder: str | Path, cfg: TrackerConfig, mode: str, work_dir: str | Path,
                   options: EvalOptions | None = None, **legacy) -> dict[str, Scores]:
    """Rows {"ompp": metrics, "chained-flow": metrics} for one annotated video, plus a row
    "ompp/occ=NAME" per other occlusion test (``options.occlusion_variants``), scored on
    the same fitted model. ``options.run`` (device, log, recorder, scene_dir) goes to
    ``run_tracker``. A BADJA-style folder is scored by ``evaluate_joints``. With
    ``options.truth`` the whole video in ``folder`` is fitted and its first frames are
    scored against the annotations of the same clip in ``truth``. The keywords that
    earlier releases took one by one still work, with a DeprecationWarning."""
    opts = legacy_eval_options(options, legacy, "evaluate_video", _VIDEO_KEYWORDS)
    truth_dir, recorder = opts.truth, opts.run.recorder
    if truth_dir is None and is_joint_video(folder):
        return evaluate_joints(folder, cfg, work_dir, opts)
    video = load_annotated(folder, truth_dir).first(opts.frames)
    q, gt, gt_occ = sample_queries(video, mode)
    n_frames = probe_video(video.frames_dir)[0]
    source = first_frames(video.frames_dir, opts.frames or n_frames, n_frames)
    res = run_tracker(source, q, cfg, work_dir, opts.run.but(
        close_recorder=False, truth=None if truth_dir is not None else (gt, gt_occ)))
    n_ann = gt.shape[1]
    if res.tracks.shape[1] < n_ann:
        raise OmppInputError(f"{video.name}: {res.tracks.shape[1]} frames, but the "
                             f"annotations cover {n_ann}")
    res = dataclasses.replace(res, tracks=res.tracks[:, :n_ann],
                              occluded=res.occluded[:, :n_ann])
    truth = Truth(q, gt, gt_occ, video.width, video.height)
    rows = {"ompp": score(truth, res.tracks, res.occluded, mode)}
    if recorder is not None:
        recorder.metrics(rows["ompp"].headline())
        recorder.close()
    rows["ompp"] = rows["ompp"].with_values(
        seconds=res.seconds.total, **{f"{k}_seconds": v for k, v in res.seconds.as_dict().items()
                                      if k != "total"})
    t0 = time.perf_counter()
    fitted = unrefined_tracks(res, q, cfg)
    if fitted is not None:
        fitted = fitted[0][:, :n_ann], fitted[1][:, :n_ann]
        rows[UNREFINED] = score(truth, *fitted, mode).with_values(
            seconds=time.perf_counter() - t0)
    for occ in opts.occlusion_variants:
        t0 = time.perf_counter()
        tracks, occluded, _, _ = track_input(res.fit.model, res.scene, q,
                                       dataclasses.replace(cfg.inference, occlusion=occ))
        tracks, occluded = tracks[:, :n_ann], occluded[:, :n_ann]
        rows[f"ompp/occ={occ}"] = score(truth, tracks, occluded, mode
                                        ).with_values(seconds=time.perf_counter() - t0)
    if opts.baseline:
        t0 = time.perf_counter()
        # a chain to a frame uses only the frames up to it: the annotated ones suffice
        bt, bo = chain_flow(_frames_of(source)[:n_ann], q)
        rows["chained-flow"] = score(truth, bt, bo, mode).with_values(
            seconds=time.perf_counter() - t0)
        split = {m: aj_split(truth, t, o, mode)
                 for m, t, o in (("fit", res.tracks, res.occluded), ("chain", bt, bo))}
        rows["ompp"] = rows["ompp"].with_values(
            **chain_comparison(truth, res.tracks, bt, bo, mode),
            **{f"{PREFIX}/aj/{m}/{k}": v for m, sp in split.items()
               for k, v in dict(AJ=sp.AJ, **sp.as_dict()).items()})
        EvalTracks(q, gt, gt_occ, res.tracks, res.occluded, bt, bo,
                   res.confidence[:, :n_ann] if res.confidence is not None else None,
                   fitted[0] if fitted is not None else None).save(work_dir)
    return rows


def first_frames(frames_dir: Path, n: int, total: int):
    """What ``run_tracker`` fits: the folder itself for the whole video (so that a scene
    prepared from it is reused), else its first ``n`` frames as a (n, H, W, 3) array."""
    return frames_dir if n >= total else read_video(frames_dir)[:n]


def _frames_of(source) -> np.ndarray:
    """The frames of what ``first_frames`` returned, read only where it is a folder."""
    return source if isinstance(source, np.ndarray) else read_video(source)


def format_table(results: dict[str, dict[str, Scores]]) -> str:
    """results[video][method] = Scores -> a text table with per-video rows and the mean
    (over the videos that have a value: AJ_reid is missing where no point comes back)."""
    methods = sorted({m for r in results.values() for m in r})
    cols = [c for c in COLUMNS if any(x.get(c) is not None for r in results.values()
                                      for x in r.values())]

    def cell(v) -> str:
        return f"{v:>10.2f}" if v is not None and np.isfinite(v) else f"{'-':>10}"

    # columns as wide as the longest name, so a long video or method name stays apart
    nv = max([16] + [len(v) + 2 for v in results])
    nm = max([14] + [len(m) + 2 for m in methods])
    lines = [f"{'video':<{nv}}{'method':<{nm}}" + "".join(f"{c:>10}" for c in cols)]
    for v, r in results.items():
        for m in methods:
            if m in r:
                lines.append(f"{v:<{nv}}{m:<{nm}}" + "".join(cell(r[m].get(c)) for c in cols))
    for m in methods:
        vals = [r[m] for r in results.values() if m in r]

        def mean(c):
            xs = [x.get(c) for x in vals if x.get(c) is not None and np.isfinite(x.get(c))]
            return float(np.mean(xs)) if xs else None

        lines.append(f"{'MEAN':<{nv}}{m:<{nm}}" + "".join(cell(mean(c)) for c in cols))
    return "\n".join(lines)


def _run_group(folder: str, runs: list[tuple[str, TrackerConfig]], mode: str, work: str,
               opts: EvalOptions) -> dict[str, Scores]:
    """Fits of one video that share prepared inputs, one after another (a worker's task);
    with ``opts.record_dir`` each writes ``record_dir/<video>/<variant>.rrd``."""
    import torch

    from ompp.common.progress import progress_mode
    torch.set_num_threads(opts.threads)
    record_dir = opts.record_dir
    out: dict[str, Scores] = {}
    scene = Path(work) / "scene"
    for k, (name, cfg) in enumerate(runs):
        # one folder per fitting setup: a run fitted before (same settings, same inputs)
        # resumes from its final checkpoint instead of fitting again
        fit_key = fit_fingerprint(cfg)
        rec = None
        if record_dir is not None:
            from ompp.viz.recording import Recorder, recording_name
            video = Path(folder).name
            rec = Recorder.to_file(Path(record_dir) / video / f"{_slug(name)}.rrd", cfg.log)
            rec.identify(recording_name(folder, cfg, name), cfg)
        with progress_mode("off"):   # the table's lines are the progress
            rows = evaluate_video(folder, cfg, mode, Path(work) / f"fit-{fit_key}", opts.but(
                baseline=opts.baseline and k == 0, occlusion_variants=(),
                run=RunOptions(device=opts.run.device, log=_quiet, scene_dir=scene,
                               recorder=rec)))
        out[name] = rows["ompp"]
        if "chained-flow" in rows:
            out["chained-flow"] = rows["chained-flow"]
    return out


def _quiet(line: str) -> None:
    """A log that drops its lines (a module function, so that it pickles)."""


def _slug(name: str) -> str:
    """A variant's name as a file name: ``full seed 3`` -> ``full_seed_3``."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def evaluate_variants(folders: list[str | Path], variants: dict[str, TrackerConfig],
                      work_root: str | Path, mode: str = "strided",
                      options: EvalOptions | None = None, **legacy
                      ) -> dict[str, dict[str, Scores]]:
    """results[video][variant] = Scores for every named config on every annotated video
    (plus "chained-flow" with ``options.baseline``), as ``evaluate_video`` scores them.

    Variants with the same preparation settings share one prepared scene per video (seeds
    and block types are fits of the same inputs). Groups run in ``options.workers``
    processes of ``options.threads`` torch threads each, largest first; one process per
    core with one thread each is the fastest use of a CPU (two threads on a busy core ran
    ten times slower). With ``options.record_dir``, every fit also writes a recording
    ``record_dir/<video>/<variant>.rrd`` (named, with its config, ground truth and
    metrics): open them together with ``ompp view`` to compare the variants in the
    viewer's recording list. Progress lines go to ``options.run.log``."""
    from concurrent.futures import ProcessPoolExecutor
    opts = legacy_eval_options(options, legacy, "evaluate_variants", _VARIANT_KEYWORDS)
    log = opts.run.log
    workers = resource_count(opts.workers, "workers", say=log)
    threads = resource_count(opts.threads, "threads", say=log)
    # what a worker process gets: no callables of the caller's (they need not pickle)
    sent = opts.but(threads=threads, occlusion_variants=(),
                    record_dir=None if opts.record_dir is None else str(opts.record_dir),
                    run=RunOptions(device=str(opts.run.device)))
    names = {str(f): load_annotated(f).name for f in folders}
    groups: dict[str, list] = {}   # preparation fingerprint -> the variants that share it
    for variant, cfg in variants.items():
        groups.setdefault(cfg.fingerprint("prep", "camera"), []).append((variant, cfg))
    tasks = []
    for folder in folders:
        name = names[str(folder)]
        for g, (fp, runs) in enumerate(groups.items()):
            tasks.append((name, (str(folder), runs, mode, str(Path(work_root) / name / fp),
                                 sent.but(baseline=opts.baseline and g == 0))))
    tasks.sort(key=lambda t: -len(t[1][1]))
    results: dict[str, dict[str, Scores]] = {name: {} for name in names.values()}

    def done(name, rows):
        results[name].update(rows)
        log(f"[eval] {name}: " + ", ".join(f"{v} AJ {m.AJ:.1f}" for v, m in rows.items()))

    if workers == 1:
        for name, args in tasks:
            done(name, _run_group(*args))
    else:
        import multiprocessing
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as ex:
            futures = [(name, ex.submit(_run_group, *args)) for name, args in tasks]
            for name, f in futures:
                done(name, f.result())
    return {v: {k: results[v][k] for k in [*variants, "chained-flow"] if k in results[v]}
            for v in results}


def summarise(values) -> dict[str, float]:
    """min, max, mean and (population) std of a list of numbers: the seed-robustness row."""
    a = np.asarray(list(values), np.float64)
    if a.size == 0:
        raise OmppInputError("summarise: expected at least one value, found none")
    return dict(min=float(a.min()), max=float(a.max()), mean=float(a.mean()),
                std=float(a.std()))
