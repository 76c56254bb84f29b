"""The one checking layer for values that come in from outside: environment variables,
paths, counts and machine resources. Each check names what was expected and what was
found, raises ``OmppInputError`` (``ompp.InputError``), and is the same function whichever
entry point called it (the command line, ``ompp.track``, a notebook), so that one bad input
gets one message everywhere.

Config fields are checked by ``ompp.config``'s ranges and flags by ``ompp.cli.parser``; both
raise the same error type. Files are checked by their readers (``data_prep.video``,
``ompp.tracking.queries``, ``ompp.tracking.tracks``, ``ompp.evaluation.datasets``), which
use ``existing_path`` here for the path itself.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Callable, TypeVar

import numpy as np

from ompp.common.errors import OmppInputError

T = TypeVar("T")

BOOL_WORDS = {"true": True, "yes": True, "on": True, "1": True,
              "false": False, "no": False, "off": False, "0": False}
"""How configuration files and shells write booleans: environment switches and bool config
fields take any of them (any case)."""


def _shown(value: str, limit: int = 40) -> str:
    return repr(value if len(value) <= limit else value[:limit] + "...")


def env_value(name: str, default: T, parse: Callable[[str], T], expected: str) -> T:
    """Environment variable ``name`` parsed by ``parse`` (which raises ValueError on a bad
    value), ``default`` where it is unset or empty. Read at the time of the call, never at
    import."""
    raw = os.environ.get(name)
    if raw is None or raw.strip() == "":
        return default
    try:
        return parse(raw.strip())
    except (ValueError, TypeError):
        raise OmppInputError(f"environment variable {name}: expected {expected}, found "
                             f"{_shown(raw)}") from None


def env_int(name: str, default: int, lo: int, hi: int | None = None) -> int:
    """A whole number in [lo, hi] from environment variable ``name``."""
    expected = f"a whole number >= {lo}" + ("" if hi is None else f" and <= {hi}")

    def parse(s: str) -> int:
        v = int(s)
        if v < lo or (hi is not None and v > hi):
            raise ValueError(s)
        return v
    return env_value(name, default, parse, expected)


def env_flag(name: str, default: bool) -> bool:
    """An on/off switch: 1, true, yes, on or 0, false, no, off (any case)."""
    def parse(s: str) -> bool:
        if s.lower() not in BOOL_WORDS:
            raise ValueError(s)
        return BOOL_WORDS[s.lower()]
    return env_value(name, default, parse, f"one of {tuple(BOOL_WORDS)}")


def env_choice(name: str, default: str, choices: tuple[str, ...]) -> str:
    """One of ``choices`` from environment variable ``name``."""
    def parse(s: str) -> str:
        if s not in choices:
            raise ValueError(s)
        return s
    return env_value(name, default, parse, f"one of {choices}")


def existing_path(path: str | Path, what: str, kind: str = "any", expected: str = "") -> Path:
    """``path`` as a Path where something of ``kind`` ("file", "folder" or "any") is there.
    A missing path and a path of the other kind get different messages: "is a file" is not
    "does not exist". ``expected`` ends the message where the path is missing ("a video
    file or a folder of frames")."""
    if kind not in ("file", "folder", "any"):
        raise ValueError(f"kind: expected 'file', 'folder' or 'any', found {kind!r}")
    if not isinstance(path, (str, os.PathLike)) or str(path) == "":
        raise OmppInputError(f"{what}: expected a path, found {path!r}")
    p = Path(path)
    if not p.exists():
        parent = next((a for a in p.parents if a.exists()), None)
        hint = ""
        if parent is not None and parent.is_file():
            hint = f" ({str(parent)!r} is a file, not a folder)"
        raise OmppInputError(f"{what} {str(p)!r} does not exist{hint}"
                             + (f": expected {expected}" if expected else ""))
    if kind == "folder" and not p.is_dir():
        raise OmppInputError(f"{what} {str(p)!r} is a file: expected a folder")
    if kind == "file" and p.is_dir():
        raise OmppInputError(f"{what} {str(p)!r} is a folder: expected a file")
    return p


def machine_cores() -> int:
    """CPU cores this process may run on (its affinity where the system tells it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


OVERSUBSCRIBE = 4
"""A thread or worker count up to this many times the cores is taken as asked (a user may
mean to share cores); beyond it the count is cut to the cores. torch's thread pool died
with SIGSEGV at a million threads."""


def resource_count(n, what: str, per_core: int = OVERSUBSCRIBE,
                   say: Callable[[str], None] | None = None) -> int:
    """A thread, job or worker count: a whole number >= 1, refused otherwise; above
    ``per_core`` x the machine's cores cut to the cores, said in one line through ``say``."""
    v = whole_number(n, what, 1)
    cores = machine_cores()
    if v > per_core * cores:
        (say or (lambda m: None))(f"ompp: warning: {what} {v} is more than {per_core} x this "
                                  f"machine's {cores} core(s); using {cores}")
        return cores
    return v


def whole_number(value, what: str, lo: int | None = None) -> int:
    """``value`` as an int when it is one (an int, or a float or NumPy number with no
    fraction), at least ``lo``; else InputError. ``2.5`` is not taken as 2."""
    ok = not isinstance(value, bool) and isinstance(value, (int, float, np.integer,
                                                              np.floating))
    if ok and isinstance(value, (float, np.floating)):
        # math, not numpy: an int beyond 64 bits is whole, and numpy cannot take it
        ok = math.isfinite(value) and value == int(value)
    if not ok or (lo is not None and int(value) < lo):
        raise OmppInputError(f"{what}: expected a whole number"
                             + ("" if lo is None else f" >= {lo}") + f", found {value!r}")
    return int(value)


def real_array(value, what: str) -> np.ndarray:
    """``value`` as a float64 array where it holds real numbers (bool, int, unsigned or
    float); else InputError naming what it holds. Complex values would lose their imaginary
    part without a word; text, bytes and objects do not convert."""
    try:
        a = np.asarray(value)
    except (ValueError, TypeError) as e:   # ragged nested lists
        raise OmppInputError(f"{what}: expected an array of numbers, found "
                             f"{type(value).__name__} ({str(e)[:60]})") from None
    if a.dtype.kind not in "biuf":
        raise OmppInputError(f"{what}: expected real numbers, found {a.dtype} values")
    return a.astype(np.float64)


def memory_available() -> int | None:
    """Bytes of memory this machine can still give (``MemAvailable``), None where unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def memory_need(nbytes: float, what: str) -> None:
    """Refuse, in one line and before any work, a setting whose memory (``nbytes``, an
    estimate) is more than this machine has available: the kernel would kill the run
    instead, with no message."""
    free = memory_available()
    if free is not None and nbytes > free:
        raise OmppInputError(f"{what} need about {nbytes / 2 ** 30:.1f} GiB; this machine has "
                             f"{free / 2 ** 30:.1f} GiB available: lower it")


MIN_FRAMES = 2
"""Frames a video needs: tracking is between frames."""


def frame_count(n: int, what: str) -> None:
    """Refuse a video of fewer than ``MIN_FRAMES`` frames, with the same words wherever it
    came from (a file, a folder, an array)."""
    if n < MIN_FRAMES:
        raise OmppInputError(f"{what} has {n} frame(s): tracking needs at least {MIN_FRAMES}")
