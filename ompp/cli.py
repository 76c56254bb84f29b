"""The ``ompp`` command line: demo, track, eval. Bad input ends with a one-line error."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from ompp.config import ABLATIONS, PRESETS, preset, with_ablation
from ompp.device import resolve_device
from ompp.errors import OmppInputError


def log(msg: str) -> None:
    print(msg, flush=True)


def build_config(args):
    cfg = preset(args.preset)
    if getattr(args, "ablation", "full") != "full":
        cfg = with_ablation(cfg, args.ablation)
    from ompp.pipeline import with_priors, with_seed
    cfg = with_priors(cfg, flow=args.flow, flow_weights=args.flow_weights, depth=args.depth,
                      depth_weights=args.depth_weights, matches=args.matches,
                      dino_weights=args.dino_weights)
    return with_seed(cfg, args.seed)


def write_tracks(path: Path, tracks, occluded, queries) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, tracks=tracks.astype(np.float32), occluded=occluded.astype(bool),
             queries=np.asarray(queries))


def write_overlay(path: Path, frames, tracks, occluded, max_tracks: int = 80) -> None:
    from data_prep.video import write_video
    from ompp.overlay import draw_tracks
    keep = np.linspace(0, len(tracks) - 1, min(max_tracks, len(tracks))).round().astype(int)
    write_video(path, draw_tracks(frames, tracks[keep], occluded[keep]))


def cmd_demo(args) -> int:
    from data_prep.synthetic import SyntheticSpec, make_video
    from ompp.evaluate import load_annotated, score
    from ompp.metrics import strided_queries
    from ompp.pipeline import run_tracker
    cfg = build_config(args)
    out = Path(args.out)
    t0 = time.perf_counter()
    video = make_video(SyntheticSpec(seed=args.seed or 0))
    folder = video.save(out / "video")
    log(f"[demo] synthetic video: {video.frames.shape[0]} frames "
        f"{video.frames.shape[2]}x{video.frames.shape[1]}, {len(video.points)} tracks -> {folder}")
    ann = load_annotated(folder)
    q, gt, gt_occ = strided_queries(ann.points, ann.occluded)
    rec = open_recorder(args.rrd, cfg)
    res = run_tracker(folder / "frames", q, cfg, out / "work", device=resolve_device(args.device),
                      log=log, recorder=rec)
    m = score(ann, q, gt, gt_occ, res.tracks, res.occluded, "strided")
    write_tracks(out / "tracks.npz", res.tracks, res.occluded, q)
    write_overlay(out / "overlay.mp4", video.frames, res.tracks, res.occluded)
    log(f"[demo] strided, {len(q)} queries: AJ {m['AJ']:.1f}  delta_avg {m['delta_avg']:.1f}  "
        f"OA {m['OA']:.1f}  TC {m['TC']:.2f}")
    log(f"[demo] wrote {out / 'tracks.npz'} and {out / 'overlay.mp4'} "
        f"({time.perf_counter() - t0:.0f} s in all)")
    report_recording(args.rrd)
    return 0


def cmd_track(args) -> int:
    from ompp.pipeline import run_tracker
    from ompp.queries import load_queries
    cfg = build_config(args)
    queries = load_queries(args.queries)
    out = Path(args.out)
    if out.suffix != ".npz":
        raise OmppInputError(f"--out {str(out)!r}: expected a path ending in .npz")
    work = Path(args.work) if args.work else out.with_name(out.stem + "_work")
    log(f"[track] {len(queries)} queries, preset {cfg.name}, work folder {work}")
    res = run_tracker(args.input, queries, cfg, work, device=resolve_device(args.device), log=log,
                      recorder=open_recorder(args.rrd, cfg))
    write_tracks(out, res.tracks, res.occluded, queries)
    log(f"[track] wrote {out}")
    report_recording(args.rrd)
    if args.overlay:
        from data_prep.video import read_video
        write_overlay(Path(args.overlay), read_video(args.input), res.tracks, res.occluded)
        log(f"[track] wrote {args.overlay}")
    return 0


def open_recorder(path, cfg):
    if not path:
        return None
    from ompp.rerun_log import Recorder
    return Recorder.to_file(path, cfg.log)


def report_recording(path) -> None:
    if path:
        log(f"[rerun] wrote {path} ({Path(path).stat().st_size / 2 ** 20:.1f} MiB); "
            f"open it with: ompp view {path}")


def cmd_view(args) -> int:
    """Open a recording in the Rerun viewer (native, or the web viewer with --web)."""
    import shutil
    import subprocess
    p = Path(args.path)
    if p.suffix != ".rrd" or not p.is_file():
        raise OmppInputError(f"{str(p)!r}: expected an existing .rrd recording")
    exe = shutil.which("rerun")
    if exe is None:
        raise OmppInputError("the rerun viewer is not on PATH (it comes with rerun-sdk)")
    cmd = [exe, str(p)] + (["--serve-web", "--bind", args.bind] if args.web else [])
    return subprocess.call(cmd)


def cmd_eval(args) -> int:
    from ompp.evaluate import evaluate_video, format_table, list_videos
    cfg = build_config(args)
    videos = list_videos(args.dataset)
    if args.videos:
        names = set(args.videos.split(","))
        videos = [v for v in videos if v.name in names]
        if not videos:
            raise OmppInputError(f"--videos {args.videos!r} names no video of {args.dataset}")
    work = Path(args.work) if args.work else Path("ompp-eval-work")
    results = {}
    for v in videos:
        log(f"[eval] {v.name}")
        results[v.name] = evaluate_video(v, cfg, args.mode, work / v.name,
                                         device=resolve_device(args.device), log=log,
                                         baseline=not args.no_baseline,
                                         occlusion_variants=tuple(args.also_occlusion))
        r = results[v.name]["ompp"]
        log(f"[eval] {v.name}: AJ {r['AJ']:.1f} delta_avg {r['delta_avg']:.1f} OA {r['OA']:.1f}")
    log(f"\nmode {args.mode}, preset {cfg.name}, ablation {args.ablation}, seed {cfg.train.seed}")
    log(format_table(results))
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ompp", description="Track any pixel through a video "
                                "(CaDeX++ test-time optimisation).")
    sub = p.add_subparsers(dest="command", required=True)

    def common(sp):
        sp.add_argument("--preset", default="cpu", choices=sorted(PRESETS))
        sp.add_argument("--seed", type=int, default=None, help="seed (default: the preset's)")
        sp.add_argument("--device", default="auto", help="auto, cpu or cuda[:k]")
        sp.add_argument("--threads", type=int, default=None, help="torch CPU threads")
        g = sp.add_argument_group("learned priors (local weights only; default: the preset's "
                                  "weight-free inputs)")
        g.add_argument("--flow", default=None, choices=["dis", "raft"])
        g.add_argument("--flow-weights", default=None, metavar="FILE",
                       help="torchvision RAFT state dict (raft_large or raft_small)")
        g.add_argument("--depth", default=None,
                       choices=["constant", "motion", "zoedepth", "depth-anything"])
        g.add_argument("--depth-weights", default=None, metavar="DIR",
                       help="transformers folder of a ZoeDepth / Depth Anything model")
        g.add_argument("--matches", default=None, choices=["sift", "orb", "dense-sift", "dinov2", "none"])
        g.add_argument("--dino-weights", default=None, metavar="DIR",
                       help="transformers folder of a Dinov2Model")

    d = sub.add_parser("demo", help="synthetic video end to end, scored against its truth")
    d.add_argument("--out", default="ompp-demo")
    d.add_argument("--rrd", default=None, metavar="PATH", help="also write a Rerun recording")
    common(d)
    t = sub.add_parser("track", help="track queries through a video file or frame folder")
    t.add_argument("input")
    t.add_argument("--queries", required=True, help=".npy, .txt or .csv of rows t, x, y")
    t.add_argument("--out", required=True, help="output .npz (tracks, occluded, queries)")
    t.add_argument("--work", default=None, help="cache/checkpoint folder (resumable)")
    t.add_argument("--overlay", default=None, help="also write an mp4 of the tracks")
    t.add_argument("--rrd", default=None, metavar="PATH", help="also write a Rerun recording")
    common(t)
    e = sub.add_parser("eval", help="score on a TAP-Vid-style dataset folder")
    e.add_argument("dataset")
    e.add_argument("--mode", default="strided", choices=["strided", "first"])
    e.add_argument("--work", default=None)
    e.add_argument("--videos", default=None, help="comma-separated subset of video names")
    e.add_argument("--ablation", default="full", choices=ABLATIONS)
    e.add_argument("--no-baseline", action="store_true", help="skip the chained-flow rows")
    e.add_argument("--also-occlusion", nargs="*", default=[], metavar="TEST",
                   choices=["depth", "cycle", "depth+cycle", "none"],
                   help="also score these occlusion tests on the same fits")
    common(e)
    v = sub.add_parser("view", help="open a .rrd recording in the Rerun viewer")
    v.add_argument("path")
    v.add_argument("--web", action="store_true", help="serve the web viewer instead")
    v.add_argument("--bind", default="127.0.0.1", help="with --web: address to bind")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if getattr(args, "threads", None):
        torch.set_num_threads(args.threads)
    try:
        return {"demo": cmd_demo, "track": cmd_track, "eval": cmd_eval,
                "view": cmd_view}[args.command](args)
    except OmppInputError as e:
        print(f"ompp: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ompp: interrupted (rerun the same command to resume)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
