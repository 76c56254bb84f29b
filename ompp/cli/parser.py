"""The argument parser of every command: one line for a bad argument, each option's
default in its help."""

from __future__ import annotations

import argparse

from data_prep.config import DEPTH_MODEL_IDS, DINO_MODEL, DepthPriorConfig, FlowConfig, MatchConfig
from ompp.config import ABLATIONS, PRESETS, InferenceConfig, choices
from ompp.evaluation.datasets import QUERY_MODES
from ompp.evaluation.downloads import ARCHIVES
from ompp.viz.overlay import COLOUR_BY, OVERLAY_MAX_TRACKS, POSITION_COLOURS_FROM, TRAIL


class OneLineParser(argparse.ArgumentParser):
    """Bad arguments end with one line naming the problem (and where help is), as bad
    input does, instead of argparse's usage block."""

    def error(self, message: str):
        self.exit(2, f"ompp: error: {message} (see {self.prog} --help)\n")


def counted(what: str, least: int = 1):
    """An argparse type: an integer of at least ``least`` (argparse names the option
    ``what`` in its message)."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, found {text!r}")
        if v < least:
            raise argparse.ArgumentTypeError(f"expected at least {least}, found {v}")
        return v
    return parse


def positive(what: str):
    """An argparse type: a finite number above 0."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, found {text!r}")
        if not 0 < v < float("inf"):
            raise argparse.ArgumentTypeError(f"expected a number above 0, found {text}")
        return v
    return parse


MAX_SEED = 2 ** 63 - 1
"""The largest seed torch's generators take (numpy's would take more)."""


def seed_value(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer seed, found {text!r}")
    if not 0 <= v <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"expected a seed in [0, 2**63 - 1], found {v}")
    return v


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's help ends with its default (none shown where there is none)."""

    def _get_help_string(self, action):
        d = action.default
        if d is None or d is False or d == [] or d == argparse.SUPPRESS or action.help is None:
            return action.help
        return super()._get_help_string(action)


def add_common_options(sp):
    """The options of every command that fits: preset, seed, device, --set, threads,
    --iterations and the learned priors."""
    sp.add_argument("--preset", default="cpu", choices=sorted(PRESETS),
                    help="named configuration: cpu (about 10 min per 32-frame clip on "
                    "one core), paper (the release's values, GPU-sized), demo (600 steps, "
                    "the demo's default), explore (under a minute's fit, for trying "
                    "settings), tiny (seconds)")
    sp.add_argument("--seed", type=seed_value, default=None,
                    help="random seed (default: the preset's, 1234)")
    sp.add_argument("--device", default="auto", help="auto, cpu or cuda[:k]")
    sp.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                    help="override a config field, e.g. --set train.iterations=600 or "
                    "--set prep.flow.max_gap=6 (preparation fields are prep.STAGE.FIELD; "
                    "repeatable; names and types are checked)")
    sp.add_argument("--threads", type=counted("--threads"), default=None,
                    help="torch CPU threads (default: torch's; with --jobs or --ray: per "
                    "video, 1)")
    sp.add_argument("--iterations", type=counted("--iterations"), default=None, metavar="N",
                    help="fit N steps with the preset's step schedules scaled to match "
                    "(learning-rate steps, long-term weights, curriculum); the same as --set "
                    "train.iterations=N. With the preset's train.budget_frames (cpu: 32), N "
                    "is the budget of a video that long and another length gets its share")
    g = sp.add_argument_group("learned priors (local weights only; default: the preset's "
                              "weight-free inputs)")
    g.add_argument("--flow", default=None, choices=choices(FlowConfig, "method"),
                   help="optical flow: OpenCV DIS or RAFT")
    g.add_argument("--flow-weights", default=None, metavar="FILE",
                   help="torchvision RAFT state dict (raft_large or raft_small); without "
                   "it --flow raft loads torchvision's released weights through the torch "
                   "hub cache")
    g.add_argument("--depth", default=None, choices=choices(DepthPriorConfig, "method"),
                   help="depth prior")
    g.add_argument("--depth-weights", default=None, metavar="DIR|ID",
                   help="a ZoeDepth / Depth Anything model: a save_pretrained folder or a "
                   "Hugging Face model id (through its cache; default "
                   f"{DEPTH_MODEL_IDS['zoedepth']} for zoedepth)")
    g.add_argument("--matches", default=None, choices=choices(MatchConfig, "method"),
                   help="long-term matches")
    g.add_argument("--dino-weights", default=None, metavar="DIR|ID",
                   help="a Dinov2Model: a save_pretrained folder or a Hugging Face model "
                   f"id (through its cache; default {DINO_MODEL})")


def add_many_options(sp):
    """How many videos run at once: worker processes or a Ray cluster."""
    sp.add_argument("--jobs", type=counted("--jobs"), default=1,
                    help="videos at once, in worker processes (1: one by one)")
    sp.add_argument("--ray", default=None, metavar="ADDRESS",
                    help="run each video as a task on the Ray cluster at ADDRESS ('auto', "
                    "'ray://host:10001'; 'local' starts one here); needs the ray extra")


def add_query_options(sp, queries_help):
    """Exactly one of --queries, --grid or --dense (checked when the command runs)."""
    sp.add_argument("--queries", default=None, help=f".npy, .txt or .csv of {queries_help}")
    sp.add_argument("--grid", type=counted("--grid"), default=None, metavar="N",
                    help="instead of --queries: an N x N grid of points on frame "
                    "--grid-frame")
    sp.add_argument("--grid-frame", type=counted("--grid-frame", least=0), default=0,
                    metavar="FRAME", help="the frame of the --grid points")
    sp.add_argument("--dense", type=counted("--dense", least=0), default=None,
                    metavar="FRAME", help="instead of --queries: track every pixel of this "
                    "frame (the output adds grid_shape: tracks[r * columns + c] is pixel "
                    "row r, column c)")
    sp.add_argument("--dense-stride", type=counted("--dense-stride"), default=1,
                    metavar="S", help="with --dense: every S-th pixel per axis")


def add_overlay_options(sp):
    """How the overlay video draws the tracks."""
    sp.add_argument("--overlay-tracks", type=counted("--overlay-tracks", least=0),
                    default=None, metavar="N",
                    help="tracks drawn in the overlay: all of them up to "
                    f"{OVERLAY_MAX_TRACKS} (fewer on a small frame, so that they stay "
                    "apart), else that many spread over the queries (default); N: at most "
                    "N; 0: every one")
    sp.add_argument("--trail", type=counted("--trail", least=0), default=TRAIL,
                    metavar="N", help="draw each point's path over its last N frames")
    sp.add_argument("--colour-by", default="auto", choices=list(COLOUR_BY),
                    help="overlay colours: one hue per track (index), by where a track "
                    f"starts as TAP-Vid draws dense tracks (position), or position from "
                    f"{POSITION_COLOURS_FROM} tracks on (auto); confidence: every point by "
                    "the fit's confidence, red 0 to green 1")
    sp.add_argument("--fps", type=positive("--fps"), default=None,
                    help="overlay frame rate (default: the input video's; 24 for a "
                    "frame folder)")


def add_demo(sub) -> None:
    d = _command(sub, "demo", "synthetic video end to end, scored against its truth")
    d.add_argument("--out", default="ompp-demo", help="output folder")
    d.add_argument("--rrd", default=None, metavar="PATH", help="also write a Rerun recording")
    add_common_options(d)
    d.set_defaults(preset="demo")


def add_track(sub) -> None:
    t = _command(sub, "track", "track queries through a video file or frame folder")
    t.add_argument("input", help="video file or folder of frames")
    add_query_options(t, "rows t, x, y (zero-based frame, input pixels)")
    t.add_argument("--out", required=True, help="output .npz (tracks, occluded, queries)")
    t.add_argument("--work", default=None,
                   help="cache/checkpoint folder, resumable (default: OUT's name + _work)")
    t.add_argument("--overlay", default=None, metavar="MP4",
                   help="also write an H.264 mp4 of the tracks (occluded points hollow)")
    add_overlay_options(t)
    t.add_argument("--rrd", default=None, metavar="PATH", help="also write a Rerun recording")
    t.add_argument("--supervise", default=None, metavar="TRACKS.npz",
                   help="tracks of this video from another tracker, in ompp's output format "
                   "(tracks, occluded, queries), fitted as extra correspondences (weight: "
                   "--set loss.w_supervise=W)")
    add_common_options(t)


def add_eval(sub) -> None:
    e = _command(sub, "eval", "score on a TAP-Vid-style or BADJA-style dataset folder")
    e.add_argument("dataset", help="folder of annotated clips, an official TAP-Vid pickle "
                   "(tapvid_davis.pkl, tapvid_rgb_stacking.pkl, a Kinetics part), or the name "
                   f"of one fetched by `ompp data` ({', '.join(sorted(ARCHIVES))})")
    e.add_argument("--tapvid-size", type=int, default=256, metavar="N",
                   help="a TAP-Vid pickle's videos are resized to N x N, as the benchmark "
                   "does (0: as stored)")
    e.add_argument("--mode", default="strided", choices=list(QUERY_MODES),
                   help="TAP-Vid query mode")
    e.add_argument("--work", default="ompp-eval-work", help="cache/checkpoint folder "
                   "(resumable)")
    e.add_argument("--out", default=None, metavar="FILE",
                   help="also write the table to FILE (.json: every metric; else text)")
    e.add_argument("--videos", default=None, help="comma-separated subset of video names")
    e.add_argument("--ablation", default="full", choices=ABLATIONS,
                   help="the paper's ablations")
    e.add_argument("--no-baseline", action="store_true", help="skip the chained-flow rows")
    e.add_argument("--against-chain", action="store_true",
                   help="also print the fit against chained flow point by point: within "
                   "1/2/4/8 px and median error where the chain's checks pass (by frames "
                   "from the query) and fail, and what positions and visibility cost in AJ")
    e.add_argument("--truth", default=None, metavar="DIR",
                   help="score each video's first frames against the annotations of the "
                   "clip of the same name in DIR (e.g. davis_full against tapvid_davis_32f)")
    e.add_argument("--frames", type=counted("--frames", least=2), default=None, metavar="N",
                   help="fit only each video's first N frames and score the annotations "
                   "among them (default: the whole video)")
    e.add_argument("--also-occlusion", nargs="*", default=[], metavar="TEST",
                   choices=choices(InferenceConfig, "occlusion"),
                   help="also score these occlusion tests on the same fits")
    add_many_options(e)
    add_common_options(e)


def add_settings(sub) -> None:
    st = _command(sub, "settings", "print every setting of a preset (with --set and the other "
                   "options applied) and its valid values")
    add_common_options(st)


def add_data(sub) -> None:
    dl = _command(sub, "data", "fetch a public data set (TAP-Vid) into the data folder")
    dl.add_argument("name", choices=sorted(ARCHIVES), help="the data set")
    dl.add_argument("--to", default=None, metavar="DIR", help="where to unpack it (default: "
                    "$OMPP_DATA, else the user cache folder ~/.cache/ompp/data)")
    dl.add_argument("--url", default=None, help="fetch from this address instead of the "
                    "published one (a mirror; file:// works)")
    dl.add_argument("--sha256", default=None, help="refuse the download unless its SHA-256 "
                    "is this")
    dl.add_argument("--from", dest="from_file", default=None, metavar="FILE.zip",
                    help="unpack an archive downloaded by hand")


def add_track_many(sub) -> None:
    m = _command(sub, "track-many", "track many videos, in parallel processes or on Ray")
    m.add_argument("inputs", nargs="+", help="video files or frame folders")
    add_query_options(m, "rows t, x, y for every video, or a folder of NAME.npy/.txt/.csv")
    m.add_argument("--out", required=True,
                   help="output folder: NAME.npz per video and its work folder NAME_work")
    m.add_argument("--overlay", action="store_true", help="also write NAME.mp4 per video")
    m.add_argument("--rrd", action="store_true", help="also write NAME.rrd per video")
    add_overlay_options(m)
    add_many_options(m)
    add_common_options(m)


def add_view(sub) -> None:
    v = _command(sub, "view", "open .rrd recordings in the Rerun viewer (several: compare "
                 "them in its recording list)")
    v.add_argument("paths", nargs="+", metavar="PATH", help="the .rrd files")
    v.add_argument("--web", action="store_true", help="serve the web viewer instead")
    v.add_argument("--bind", default="127.0.0.1",
                   help="address the viewer's server listens on (127.0.0.1: this machine "
                   "only; 0.0.0.0 for every interface)")


def _command(sub, name: str, help_text: str) -> argparse.ArgumentParser:
    return sub.add_parser(name, help=help_text, description=help_text,
                          formatter_class=HelpFormatter)


def parser() -> argparse.ArgumentParser:
    """The ``ompp`` parser: one sub-command per ``add_*`` function."""
    from ompp import __version__
    p = OneLineParser(prog="ompp", description="Track any pixel through a video "
                      "(CaDeX++ test-time optimisation).", formatter_class=HelpFormatter)
    p.add_argument("--version", action="version", version=f"ompp {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for add in (add_demo, add_track, add_eval, add_settings, add_data, add_track_many, add_view):
        add(sub)
    return p
