"""The named presets (``paper``, ``cpu``, ``demo``, ``explore``, ``tiny``) and the edits
that make variants of them: ablations, learned priors, the seed, the occlusion fallback."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

from data_prep.config import (ChainConfig, DepthPriorConfig, FlowConfig, MatchConfig, PrepConfig,
                              VideoConfig)
from ompp.common.errors import OmppInputError
from ompp.config.inference import InferenceConfig
from ompp.config.log import LogConfig
from ompp.config.loss import LossConfig
from ompp.config.train import TrainConfig
from ompp.config.fields import _with_fields, with_fields, with_iterations
from ompp.config.tracker import TrackerConfig


def paper() -> TrackerConfig:
    """The authors' release values (22k steps of 96 pairs x 1,024 points, flows up to 16
    frames apart plus chaining, occluded-but-reliable flow for gaps under 3, the depth
    test, every trusted pixel of every pair kept: 22k steps draw hundreds of thousands of
    points per pair). GPU-sized. With ``prep.flow.weights``, ``prep.depth.weights`` and
    ``prep.features.dino_weights`` (RAFT, ZoeDepth, DINOv2) it is the release's pipeline;
    without them its weight-free inputs."""
    return TrackerConfig(name="paper", prep=PrepConfig(
        flow=FlowConfig(max_gap=16, reliable_max_gap=2, pool_points=None),
        chain=ChainConfig(max_gap=16)))


def cpu() -> TrackerConfig:
    """Best accuracy within a few minutes on one CPU core: frames at most 854 px wide,
    direct DIS flows (on frames upscaled to at least 480 rows) up to 8 frames apart chained
    up to 12, correspondences two or more frames apart kept only where their colour
    patches match (NCC >= 0.7), the weight-free three-layer motion depth prior, 2,400 steps
    of 32 pairs x 512 points, half of them long-term (larger batches cost less per point on
    a CPU), the
    release's step-based schedules scaled to the shorter run, and occlusion where both the
    relative depth test and the cycle test agree. A video of T frames gets
    ``2400 x (T / 32) ** p`` steps: p = 1 above 32 frames (75 a frame: fewer lose accuracy
    on every long video measured), p = 0.75 below (596 steps for 5 frames), never under 300;
    the finest temporal and spatial grids join after the first quarter of the steps.
    The measurements behind each choice: benchmarks/results/config_choices.md and, for the
    steps against the length, benchmarks/results/budget_curve/rungs.md."""
    return TrackerConfig(
        name="cpu",
        # ours, not the release's, for items 1, 2, 3, 5 and 7 of issue 11
        # (benchmarks/results/config_choices.md)
        prep=PrepConfig(video=VideoConfig(max_side=854),
                        # the patch test: issue 40
                        # (benchmarks/results/model_and_inputs/measurements.md)
                        flow=FlowConfig(max_gap=8, min_height=480, patch_min_ncc=0.7),
                        chain=ChainConfig(max_gap=12, restart=False, rgb_metric="mean-abs"),
                        depth=DepthPriorConfig(method="motion", motion_epipolar_px=1.5),
                        matches=MatchConfig(max_pairs=200, sift_features=1500,
                                            max_pairs_frames=32)),
        loss=LossConfig(longterm_schedule=((0, 1.0), (480, 0.1), (960, 0.01)),
                        longterm_outlier_step=960, mask_invalid=False, separate_means=False),
        train=TrainConfig(iterations=2400, pairs_per_batch=32, points_per_pair=512,
                          batch_layout="split", sample_replace=True,
                          lr_step=1600, pair_max_gap=12, curriculum_every=24,
                          checkpoint_every=200, budget_frames=32, budget_power=1.0,
                          # the budget curve (docs/budget_curve.png, issue 42's note)
                          budget_short_power=0.75, budget_min_iterations=300,
                          # coarse to fine: the finest grids held for the first quarter
                          # (issue 42: +10 and +16 delta_seg on horsejump-low, two seeds;
                          # the ten dev clips 61.11 AJ against 60.26)
                          coarse_start=0.25),
        # occluded only where the point lies behind its pixel's surface (by 5% of that
        # surface's depth: the motion prior has no scale) and that surface maps elsewhere
        # (why: benchmarks/results/config_choices.md)
        inference=InferenceConfig(occlusion="depth&cycle", depth_test="relative",
                                  eps_rel=0.05, cycle_threshold_px=16.0),
        # a snapshot every 200 steps: 12 in a fit, which keeps a 32-frame recording within
        # its 10 MiB budget (each snapshot holds every frame's depth map)
        log=LogConfig(every=200),
    )


def demo() -> TrackerConfig:
    """``ompp demo``'s settings: ``cpu`` at 600 steps (its schedules scaled, whatever the
    video's length) with DIS at full resolution (``prep.flow.dis_finest_scale=0``), so that
    the demo's 16-frame synthetic video shows its result within about 3 minutes on one core
    (figures: benchmarks/results/fresh_machine/measurements.md)."""
    cfg = with_iterations(dataclasses.replace(cpu(), name="demo"), 600)
    # the demo's video is fixed: its 600 steps are what it needs, whatever the cpu
    # preset's budget curve gives 16 frames; the coarse start was measured at 2,400 steps
    # on real clips, not on it
    return with_fields(cfg, {"prep.flow.dis_finest_scale": 0, "train.budget_frames": 0,
                             "train.coarse_start": 0.0})


EXPLORE_STEPS = 300
"""Steps of the ``explore`` preset."""
EXPLORE_POINTS_PER_PAIR = 256
"""Points per pair of the ``explore`` preset (half of ``cpu``'s)."""


def explore() -> TrackerConfig:
    """The notebooks' setting for trying hyperparameters: ``cpu`` at 300 steps (its
    schedules scaled) of half the points, with ``cpu``'s preparation, so a prepared clip
    refits in under a minute on one core. What it costs in accuracy:
    benchmarks/results/config_choices.md."""
    cfg = with_iterations(dataclasses.replace(cpu(), name="explore"), EXPLORE_STEPS)
    # without cpu's coarse start (measured at 2,400 steps, not at 300)
    return with_fields(cfg, {"train.points_per_pair": EXPLORE_POINTS_PER_PAIR,
                             "train.coarse_start": 0.0})


def tiny() -> TrackerConfig:
    """Seconds-long settings for tests and smoke runs; not for accuracy."""
    # its schedules are set as they are, not scaled from cpu's (``_with_fields``)
    return _with_fields(dataclasses.replace(cpu(), name="tiny"), {
        "prep.video.max_side": 160, "prep.flow.max_gap": 3, "prep.flow.min_height": 0,
        "prep.chain.max_gap": 4, "prep.matches.sift_features": 300,
        "prep.matches.max_pairs": 20, "grids.spatial_resolutions": (8, 24),
        "train.iterations": 60, "train.pairs_per_batch": 8, "train.points_per_pair": 64,
        "train.checkpoint_every": 20, "train.lr_step": 1000, "train.curriculum_every": 10,
        # a test's steps are its own, whatever its video's length; no coarse start (a
        # test that wants one sets it)
        "train.budget_frames": 0, "train.coarse_start": 0.0}, "")


PRESETS = {"paper": paper, "cpu": cpu, "demo": demo, "explore": explore, "tiny": tiny}

ABLATIONS = ("full", "no-depth", "no-longterm", "no-cadex")


def preset(name: str) -> TrackerConfig:
    """The named preset (``paper``, ``cpu``, ``demo``, ``explore`` or ``tiny``)."""
    if name not in PRESETS:
        raise OmppInputError(f"unknown preset {name!r}: expected one of {sorted(PRESETS)}")
    return PRESETS[name]()


def choices(section: type, name: str) -> list[str]:
    """The values a ``Literal`` field of a config dataclass admits (``choices(FlowConfig,
    "method")`` -> ["dis", "raft"]): the CLI's choices, written once, in the config."""
    import typing
    hint = typing.get_type_hints(section)[name]
    values = typing.get_args(hint)
    if typing.get_origin(hint) is not Literal or not values:
        raise TypeError(f"{section.__name__}.{name} is not a Literal field")
    return list(values)


def with_ablation(cfg: TrackerConfig, ablation: str) -> TrackerConfig:
    """The paper's ablations as configuration changes.

    ``no-depth``: constant depth, depth maps frozen, depth losses off, the cycle test
    (``occlusion_fallback``);
    ``no-longterm``: no long-term matches; ``no-cadex``: affine coupling blocks.
    """
    if ablation not in ABLATIONS:
        raise OmppInputError(f"unknown ablation {ablation!r}: expected one of {ABLATIONS}")
    if ablation == "no-depth":
        # without depth the depth test finds no occluders: the ablation has the cycle test
        return occlusion_fallback(with_fields(cfg, {
            "prep.depth.method": "constant", "depth.optimise": False, "loss.w_depth": 0.0,
            "loss.w_depth_prior": 0.0, "loss.w_depth_grad": 0.0}))[0]
    if ablation == "no-longterm":
        return with_fields(cfg, {"prep.matches.method": "none", "train.longterm_fraction": 0.0,
                                 "train.longterm_pairs": 0})
    if ablation == "no-cadex":
        return with_fields(cfg, {"deform.block": "affine"})
    return cfg


@dataclass(frozen=True)
class Priors:
    """The inputs a run is prepared from, by name (None: the preset's): ``flow`` (a flow
    method), ``flow_weights`` (RAFT weights), ``depth`` and ``depth_weights``, ``matches``
    (a long-term matcher) and ``dino_weights``; the command line's ``--flow`` ...
    ``--dino-weights``."""

    flow: str | None = None
    flow_weights: str | None = None
    depth: str | None = None
    depth_weights: str | None = None
    matches: str | None = None
    dino_weights: str | None = None


def with_priors(cfg: TrackerConfig, priors: Priors | None = None, **named) -> TrackerConfig:
    """The config with the inputs of ``priors`` (or the same fields given by name, as
    ``with_priors(cfg, flow="raft")``; None: keep the preset's); a weights path implies its
    model (``flow_weights`` alone means RAFT). Paths are checked here, before any work; a
    learned model without weights loads its released ones through its library's cache, and
    ``depth_weights`` / ``dino_weights`` may also be Hugging Face model ids."""
    from data_prep.weights import model_reference, weights_file
    pr = dataclasses.replace(priors or Priors(), **named)
    flow, flow_weights, depth, depth_weights = (pr.flow, pr.flow_weights, pr.depth,
                                                pr.depth_weights)
    matches, dino_weights = pr.matches, pr.dino_weights
    r = dataclasses.replace
    p = cfg.prep
    fl = r(p.flow, method=flow or ("raft" if flow_weights else p.flow.method),
           weights=flow_weights or p.flow.weights)
    de = r(p.depth, method=depth or ("zoedepth" if depth_weights else p.depth.method),
           weights=depth_weights or p.depth.weights)
    ma = r(p.matches, method=matches or ("dinov2" if dino_weights else p.matches.method))
    fe = r(p.features, dino_weights=dino_weights or p.features.dino_weights)
    if fl.method == "raft" and fl.weights:
        fl = r(fl, weights=str(weights_file(fl.weights, "RAFT flow", "--flow-weights").resolve()))
    if de.learned() and de.weights:
        de = r(de, weights=model_reference(de.weights, f"{de.method} depth", "--depth-weights"))
    if ma.method == "dinov2" and fe.dino_weights:
        fe = r(fe, dino_weights=model_reference(fe.dino_weights, "DINOv2 matches",
                                                "--dino-weights"))
    return r(cfg, prep=r(p, flow=fl, depth=de, matches=ma, features=fe))


def occlusion_warning(cfg: TrackerConfig) -> str | None:
    """The line a run logs when its config asks for a depth test under a constant depth
    prior (it runs as given, and calls every point visible); None otherwise."""
    if occlusion_fallback(cfg)[1] is None:
        return None
    return (f"[config] warning: the {cfg.inference.occlusion!r} occlusion test under a "
            "constant depth prior finds no occluders (every point will be visible): set "
            "inference.occlusion=cycle, or give depth weights")


def with_seed(cfg: TrackerConfig, seed: int | None) -> TrackerConfig:
    if seed is None:
        return cfg
    return dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, seed=seed))


def occlusion_fallback(cfg: TrackerConfig) -> tuple[TrackerConfig, str | None]:
    """Under a constant depth prior (the ``paper`` preset without depth weights) every
    surface starts at one depth, so the depth test finds no occluder and calls every point
    visible. Such a config gets the cycle test instead; returns it and a one-line note (None
    when nothing changed). Applied where a config is built (the command line before its
    ``--set``, ``ompp.track`` with a named preset, the ``no-depth`` ablation), never inside
    a run: the config a run is given is the one it runs (``occlusion_warning``)."""
    occ = cfg.inference.occlusion
    if cfg.prep.depth.method != "constant" or "depth" not in occ:
        return cfg, None
    new = dataclasses.replace(cfg, inference=dataclasses.replace(cfg.inference,
                                                                 occlusion="cycle"))
    return new, (f"[config] a constant depth prior gives the {occ!r} occlusion test no "
                 "occluders: using the cycle test (give depth weights, e.g. --depth-weights, "
                 "for the paper's depth test)")
