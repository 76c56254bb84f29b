"""From command-line options to a ``TrackerConfig``: the preset, the learned priors,
the seed, ``--iterations`` and ``--set``; and the run's device and log line."""

from __future__ import annotations

from ompp.common.errors import OmppInputError
from ompp.config import preset, with_ablation, with_fields, with_iterations


def resolve_device(name):
    from ompp.common.device import resolve_device as resolve
    return resolve(name)


def log(msg: str) -> None:
    print(msg, flush=True)


def build_config(args):
    cfg = preset(args.preset)
    if getattr(args, "ablation", "full") != "full":
        cfg = with_ablation(cfg, args.ablation)
    from ompp.config import occlusion_fallback, with_priors, with_seed
    cfg = with_priors(cfg, flow=args.flow, flow_weights=args.flow_weights, depth=args.depth,
                      depth_weights=args.depth_weights, matches=args.matches,
                      dino_weights=args.dino_weights)
    cfg = with_seed(cfg, args.seed)
    # before --set, so that a test set by hand is the one that runs
    cfg, note = occlusion_fallback(cfg)
    if note:
        log(note)
    if getattr(args, "iterations", None) is not None:
        cfg = with_iterations(cfg, args.iterations)
        log(f"[config] {args.iterations} steps, schedules scaled")
    if getattr(args, "set", None):
        cfg = with_fields(cfg, parse_settings(args.set))
        log(f"[config] {', '.join(args.set)}")
    return cfg


def parse_settings(items: list[str]) -> dict[str, object]:
    """``["train.iterations=600", "grids.spatial_resolutions=(8, 64)"]`` -> a dict for
    ``with_fields`` (values read as Python literals, else kept as text)."""
    import ast
    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name:
            raise OmppInputError(f"--set {item!r}: expected section.field=value")
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            value = text
        out[name.strip()] = None if text.strip() == "None" else value
    return out
