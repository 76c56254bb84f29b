"""``RunOptions``: how one video is run, beside what it is (the source and its queries), its
settings (``TrackerConfig``) and its work folder. Built once at each entry point (the
command line, ``ompp.track``, eval, the notebooks) and handed down whole, instead of the
same nine arguments passed hand to hand through every layer."""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ompp.common.errors import OmppInputError


@dataclass(frozen=True)
class RunOptions:
    """How one video is run.

    device: a torch device or its name (``ompp.common.device.resolve_device`` picks one).
    log: where progress lines go. on_step: called after each fit step with its record.
    recorder: an ``ompp.viz.recording.Recorder`` that gets the inputs, the fit and the
    tracks (None: nothing recorded); close_recorder: close it at the end (False: the caller
    logs metrics after scoring, then closes it). scene_dir: the prepared inputs' folder
    (None: ``WORK/scene``), so that runs differing only in fitting share them. truth:
    (Q, T, 2) input-pixel tracks and (Q, T) occlusion, where known, for the recording.
    supervise: tracks of this video from another tracker (with ``tracks`` and
    ``occluded``, such as ``ompp.Tracks``). sink: gets the tracks in query order
    (``ompp.common.outputs.TracksWriter``) instead of the result holding them.
    strategies: ``ompp.fit.strategies.FitStrategy`` objects, changes to the fit that the
    presets do not make (measured and rejected as defaults: docs/rejected-options.md)."""

    device: object = "cpu"
    log: Callable[[str], None] = print
    on_step: Callable | None = None
    recorder: object | None = None
    close_recorder: bool = True
    scene_dir: str | Path | None = None
    truth: tuple | None = None
    supervise: object | None = None
    sink: object | None = None
    strategies: tuple = ()

    def __post_init__(self):
        # checked by what a strategy must have: the options sit below the fit, which
        # defines the FitStrategy base, and may not import it
        items = (self.strategies,) if hasattr(self.strategies, "reweight") else self.strategies
        try:
            items = tuple(items)
        except TypeError:
            items = (items,)
        for s in items:
            if not (callable(getattr(s, "reweight", None))
                    and callable(getattr(s, "edit_gradients", None))):
                raise OmppInputError(f"strategies: expected ompp.fit.strategies.FitStrategy "
                                     f"objects, found {type(s).__name__}")
        object.__setattr__(self, "strategies", items)

    def but(self, **changes) -> "RunOptions":
        """These options with some fields changed."""
        return dataclasses.replace(self, **changes)


FIELDS = tuple(f.name for f in dataclasses.fields(RunOptions))

REMOVED_IN = "0.3.0"
"""The release that removes every deprecated alias (old module paths, old keyword
arguments); CHANGELOG.md lists them. Each DeprecationWarning names it."""


def with_old_keywords(options, given: dict, where: str, kind: type, accepted,
                      apply: Callable[[object, dict], object]):
    """``options`` (an instance of ``kind``, or None for its defaults) with the keyword
    arguments ``given`` that earlier releases took one by one put in by ``apply``, and a
    DeprecationWarning naming the new way. A keyword not in ``accepted`` is a TypeError,
    as Python would raise; so is an ``options`` of another type (an old positional
    argument where the options object now stands)."""
    unknown = sorted(set(given) - set(accepted))
    if unknown:
        raise TypeError(f"{where}() got unexpected keyword arguments {unknown}")
    if options is not None and not isinstance(options, kind):
        raise TypeError(f"{where}(): expected options={kind.__name__}(...), found "
                        f"{type(options).__name__} {options!r:.60}")
    options = kind() if options is None else options
    if not given:
        return options
    names = ", ".join(sorted(given))
    warnings.warn(f"{where}(..., {names}=...): pass options={kind.__name__}({names}=...) "
                  f"instead ({kind.__module__}; the keywords go in {REMOVED_IN})",
                  DeprecationWarning, stacklevel=4)
    return apply(options, given)


def legacy_options(options: RunOptions | None, given: dict, where: str) -> RunOptions:
    """``options`` with the keyword arguments ``given`` that earlier releases took one by one
    (``run_tracker(..., device=..., log=...)``), with a DeprecationWarning naming the new
    way (``with_old_keywords``)."""
    return with_old_keywords(options, given, where, RunOptions, FIELDS,
                             lambda o, g: dataclasses.replace(o, **g))
