"""Changing a config by name: ``with_fields`` (dotted names, checked types and ranges, as
``--set`` and the notebooks' controls use it), ``with_iterations`` (steps with every
schedule scaled), ``for_frames`` (the steps a video's length gets, ``budget_steps``) and
``field_value``."""

from __future__ import annotations

import dataclasses
import math

from ompp.common.checks import BOOL_WORDS
from ompp.common.errors import OmppInputError
from ompp.config.tracker import TrackerConfig


def with_iterations(cfg: TrackerConfig, iterations: int) -> TrackerConfig:
    """The config fitted for ``iterations`` steps with every step-based schedule (learning
    rate steps, long-term weight schedule and outlier start, curriculum growth) scaled by
    the same factor, so that a shorter or longer fit keeps the preset's proportions."""
    if iterations < 1:
        raise OmppInputError(f"iterations: expected at least 1, found {iterations}")
    f = iterations / cfg.train.iterations
    r = dataclasses.replace

    def scaled(n: int) -> int:
        return max(1, round(n * f))

    return r(cfg, train=r(cfg.train, iterations=iterations, lr_step=scaled(cfg.train.lr_step),
                          curriculum_every=scaled(cfg.train.curriculum_every)),
             loss=r(cfg.loss, longterm_schedule=tuple((0 if s == 0 else scaled(s), w)
                                                      for s, w in cfg.loss.longterm_schedule),
                    longterm_outlier_step=scaled(cfg.loss.longterm_outlier_step)))


def budget_exponent(train, n_frames: int) -> float:
    """The exponent p of ``budget_steps`` for a video of ``n_frames`` frames:
    ``budget_power`` above ``train.budget_frames``, ``budget_short_power`` below it."""
    return train.budget_power if n_frames > train.budget_frames else train.budget_short_power


def budget_steps(train, n_frames: int) -> int:
    """The steps a video of ``n_frames`` frames gets from ``train`` (a ``TrainConfig``):
    ``iterations * (n_frames / budget_frames) ** p`` (p from ``budget_exponent``), at least
    ``budget_min_iterations`` (and at most ``iterations``) below ``budget_frames``;
    ``iterations`` when ``budget_frames`` is 0."""
    b = train.budget_frames
    if b <= 0 or n_frames == b:
        return train.iterations
    steps = round(train.iterations * (n_frames / b) ** budget_exponent(train, n_frames))
    if n_frames > b:
        return max(1, steps)
    return min(train.iterations, max(train.budget_min_iterations, steps))


def budget_line(train, n_frames: int) -> str:
    """What ``budget_steps`` chose and why, as a fit's first line says it:
    "90 frames: 2400 steps (2400 x (90/32)^0, train.budget_*)"."""
    return (f"{n_frames} frames: {budget_steps(train, n_frames)} steps ({train.iterations} x "
            f"({n_frames}/{train.budget_frames})^{budget_exponent(train, n_frames):g}, "
            f"train.budget_*)")


def for_frames(cfg: TrackerConfig, n_frames: int) -> TrackerConfig:
    """The config that fits a video of ``n_frames`` frames: with ``train.budget_frames``
    set, ``budget_steps`` steps (``with_iterations``, schedules scaled); ``cfg`` itself
    where that is its own ``iterations``."""
    steps = budget_steps(cfg.train, n_frames)
    if steps == cfg.train.iterations:
        return cfg
    scaled = with_iterations(cfg, steps)
    # the scaled config holds its own budget: scaling it again changes nothing
    return dataclasses.replace(scaled, train=dataclasses.replace(scaled.train, budget_frames=0))


def field_value(cfg, name: str):
    """The value at a dotted path (``field_value(cfg, "prep.flow.max_gap")``), the names
    ``with_fields`` takes."""
    value = cfg
    for i, part in enumerate(name.split(".")):
        if not dataclasses.is_dataclass(value) or not hasattr(value, part):
            raise OmppInputError(f"config field {name!r}: no field "
                                 f"{'.'.join(name.split('.')[:i + 1])!r}")
        value = getattr(value, part)
    return value


def with_fields(cfg, values: dict[str, object]):
    """The config with fields named by dotted paths replaced, e.g.
    ``{"train.lr_deform": 1e-3, "prep.flow.max_gap": 6, "grids.spatial_resolutions": (8, 64)}``
    (any depth: ``prep.matches.dino_filters.local_radius``); the notebooks' controls, the
    CLI's ``--set`` and the experiments build their configs this way. Names and value types
    are checked: a typo is an error, not a silently ignored setting.

    ``train.iterations`` means the same here as ``--iterations`` and the notebooks' control:
    the fit's steps with every step schedule scaled to match (``with_iterations``); a
    schedule field set in the same call is taken as given."""
    values = dict(values)
    if isinstance(cfg, TrackerConfig) and "train.iterations" in values:
        steps = _with_fields(cfg, {"train.iterations": values.pop("train.iterations")}, "")
        cfg = with_iterations(cfg, steps.train.iterations)
    return _with_fields(cfg, values, "")


def _with_fields(cfg, values: dict[str, object], prefix: str):
    names = [f.name for f in dataclasses.fields(cfg)]
    nested: dict[str, dict[str, object]] = {}
    direct: dict[str, object] = {}
    for name, value in values.items():
        head, _, rest = name.partition(".")
        full = prefix + name
        if head not in names:
            raise OmppInputError(f"config field {full!r}: {prefix.rstrip('.') or 'the config'} "
                                 f"has no field {head!r}; expected one of {names}")
        sub = getattr(cfg, head)
        if dataclasses.is_dataclass(sub):
            if not rest:
                raise OmppInputError(
                    f"config field {full!r} is a section: expected '{full}.field' with a "
                    f"field of {[f.name for f in dataclasses.fields(sub)]}")
            nested.setdefault(head, {})[rest] = value
        elif rest:
            raise OmppInputError(f"config field {full!r}: {prefix + head} is a value, not a "
                                 "section")
        else:
            direct[head] = _checked(cfg, head, value, full)
    for head, kv in nested.items():
        direct[head] = _with_fields(getattr(cfg, head), kv, f"{prefix}{head}.")
    return dataclasses.replace(cfg, **direct)


def _as_bool(value):
    if isinstance(value, bool):
        return value
    if isinstance(value, int) and value in (0, 1):
        return bool(value)
    if isinstance(value, str) and value.strip().lower() in BOOL_WORDS:
        return BOOL_WORDS[value.strip().lower()]
    return value


def _checked(cfg, key: str, value, full: str):
    """``value`` as the type of ``cfg.key``, or an error naming what was expected."""
    old = getattr(cfg, key)
    optional = "None" in str(next(f.type for f in dataclasses.fields(cfg) if f.name == key))
    if value is None and optional:
        return None
    if isinstance(old, bool):
        value = _as_bool(value)
        if not isinstance(value, bool):
            raise OmppInputError(f"config field {full!r}: expected true or false (or "
                                 f"yes/no, on/off, 1/0), found {value!r}")
    if isinstance(old, bool) != isinstance(value, bool) or (
            isinstance(old, (int, float)) and not isinstance(old, bool)
            and not isinstance(value, (int, float))) or (
            isinstance(old, tuple) and not isinstance(value, (tuple, list))):
        raise OmppInputError(f"config field {full!r}: expected a value like {old!r}, "
                             f"found {value!r}")
    if isinstance(old, int) and not isinstance(old, bool) and isinstance(value, float):
        if not math.isfinite(value) or value != int(value):
            raise OmppInputError(f"config field {full!r}: expected an integer, found "
                                 f"{value!r}")
        value = int(value)
    if isinstance(value, list):
        value = tuple(value)
    return value
