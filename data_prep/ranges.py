"""Valid values of the configuration's fields, checked whenever a config is built.

Every numeric field of every config dataclass (``data_prep/config.py``, ``ompp/config/``)
names its valid range in the class's ``RANGES``; choices (``Literal`` fields) are checked
against their choices. The check runs in ``__post_init__``, so ``--set``, the presets, the
notebooks' widgets and the Python API (``TrainConfig(iterations=0)``,
``dataclasses.replace``) all refuse the same values with the same message, before any work.
``describe`` writes a field's range for help texts and ``TrackerConfig.as_text``.

A range is what the code can run with and what can make sense, not a recommendation: a
learning rate of 0.5 is allowed and fits badly; one of 10, or a negative one, is refused.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass

from ompp.common.errors import OmppInputError


@dataclass(frozen=True)
class Range:
    """``lo <= value <= hi`` (``lo < value`` when ``lo_open``; odd integers only when
    ``odd``); None: no bound. For a tuple field the range holds for each element; a field
    typed ``X | None`` may also be None."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    odd: bool = False

    def holds(self, v: float) -> bool:
        if not math.isfinite(v):
            return False
        if self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo):
            return False
        if self.hi is not None and v > self.hi:
            return False
        return not self.odd or int(v) % 2 == 1

    def text(self, integer: bool) -> str:
        kind = "an odd integer" if self.odd else "an integer" if integer else "a number"
        lo = None if self.lo is None else _number(self.lo)
        hi = None if self.hi is None else _number(self.hi)
        if lo is not None and hi is not None:
            return f"{kind} in {'(' if self.lo_open else '['}{lo}, {hi}]"
        if lo is not None:
            return f"{kind} {'above' if self.lo_open else 'of at least'} {lo}"
        if hi is not None:
            return f"{kind} of at most {hi}"
        return f"{kind}, finite"


def _number(v: float) -> str:
    return f"{int(v):,}" if float(v).is_integer() and abs(v) < 1e15 else f"{v:g}"


def at_least(lo: float, hi: float | None = None) -> Range:
    return Range(lo, hi)


def above(lo: float, hi: float | None = None) -> Range:
    return Range(lo, hi, lo_open=True)


def fraction() -> Range:
    """A share or probability, [0, 1]."""
    return Range(0.0, 1.0)


def odd(lo: int, hi: int) -> Range:
    return Range(lo, hi, odd=True)


COUNT_MAX = 100_000_000
"""Upper bound of counts (steps, points, pairs): large enough for any real run, small
enough that a typo (an extra few zeros) is caught before it allocates."""
WEIGHT_MAX = 1e6
"""Upper bound of loss weights and factors."""
PIXELS_MAX = 1e5
"""Upper bound of pixel distances and sizes."""


def _hints(cls) -> dict[str, object]:
    cached = cls.__dict__.get("_ompp_hints")
    if cached is None:
        cached = typing.get_type_hints(cls)
        setattr(cls, "_ompp_hints", cached)
    return cached


def _is_integer_type(hint) -> bool:
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    if hint is int:
        return True
    if typing.get_origin(hint) in (typing.Union, getattr(__import__("types"), "UnionType")):
        return args == [int]
    if typing.get_origin(hint) is tuple:
        return bool(args) and args[0] is int
    return False


def numeric_fields(cls) -> list[str]:
    """The fields of config dataclass ``cls`` that hold numbers (or tuples of numbers,
    or None or a number), booleans excluded: those that must have a range."""
    out = []
    for f in dataclasses.fields(cls):
        hint = _hints(cls)[f.name]
        flat = [hint, *typing.get_args(hint)]
        for h in list(flat):
            flat += typing.get_args(h)
        if bool in flat:
            continue
        if any(h in (int, float) for h in flat):
            out.append(f.name)
    return out


def _numbers(value) -> list:
    if isinstance(value, tuple):
        return [x for v in value for x in _numbers(v)]
    return [value]


def check_fields(obj) -> None:
    """OmppInputError naming the first field of ``obj`` (a config dataclass with
    ``SECTION`` and ``RANGES``) whose value is outside its range or choices."""
    cls = type(obj)
    ranges: dict[str, Range] = cls.RANGES
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        name = f"{cls.SECTION}.{f.name}"
        hint = _hints(cls)[f.name]
        if typing.get_origin(hint) is typing.Literal and value not in typing.get_args(hint):
            raise OmppInputError(f"config field {name!r}: expected one of "
                                 f"{list(typing.get_args(hint))}, found {value!r}")
        if value is None:
            if type(None) not in typing.get_args(hint):
                raise OmppInputError(f"config field {name!r}: expected a value, found None")
            continue
        rng = ranges.get(f.name)
        if rng is None:
            continue
        integer = _is_integer_type(hint)
        for v in _numbers(value):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or (
                    integer and not isinstance(v, int)):
                raise OmppInputError(f"config field {name!r}: expected {rng.text(integer)}, "
                                     f"found {value!r}")
            if not rng.holds(v):
                raise OmppInputError(f"config field {name!r}: expected {rng.text(integer)}, "
                                     f"found {value!r}")


def describe(cls, name: str) -> str:
    """The valid values of field ``name`` of config class ``cls``, in words ('' when it has
    no range: a string, a boolean or a sub-config)."""
    hint = _hints(cls)[name]
    if typing.get_origin(hint) is typing.Literal:
        return "one of " + ", ".join(map(str, typing.get_args(hint)))
    rng = cls.RANGES.get(name)
    if rng is None:
        return ""
    text = rng.text(_is_integer_type(hint))
    if typing.get_origin(hint) is tuple:
        text = "each " + text
    if type(None) in typing.get_args(hint):
        text += ", or None"
    return text
