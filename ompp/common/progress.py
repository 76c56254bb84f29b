"""Progress of the long loops (flow pairs, fitting, tracking): a tqdm bar with rate and ETA
on a terminal or in a notebook, one line per tenth in logs that are not interactive.

The mode is ``auto`` unless ``OMPP_PROGRESS`` (``bar``, ``lines`` or ``off``) or
``progress_mode`` says otherwise: ``auto`` draws bars when standard error is a terminal or
the code runs in a Jupyter kernel, and writes lines otherwise (files, CI, worker processes).
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import sys
import time
from typing import Callable, Iterator

from ompp.common.checks import env_choice
from ompp.common.errors import OmppInputError

MODES = ("auto", "bar", "lines", "off")

_mode: contextvars.ContextVar[str | None] = contextvars.ContextVar("ompp_progress", default=None)


def _chosen() -> str:
    mode = _mode.get() or env_choice("OMPP_PROGRESS", "auto", MODES)
    if mode != "auto":
        return mode
    interactive = getattr(sys.stderr, "isatty", lambda: False)() or "ipykernel" in sys.modules
    return "bar" if interactive else "lines"


@contextlib.contextmanager
def progress_mode(mode: str) -> Iterator[None]:
    """Within this block, progress is shown as ``mode`` (one of ``MODES``)."""
    if mode not in MODES:
        raise OmppInputError(f"progress mode: expected one of {MODES}, found {mode!r}")
    token = _mode.set(mode)
    try:
        yield
    finally:
        _mode.reset(token)


FALLBACK_COLUMNS, FALLBACK_ROWS = 80, 24
"""Bar width and screen height assumed on a terminal that reports no size."""


def _terminal_width() -> int:
    try:
        return os.get_terminal_size(sys.stderr.fileno()).columns
    except (OSError, ValueError, AttributeError):
        # a display hint the shell sets, not an input of ours: a bad value is no width
        columns = os.environ.get("COLUMNS", "").strip()
        return int(columns) if columns.isdigit() else 0


class Progress:
    """``total`` steps of the task ``tag`` (as in ``[fit]``); ``update`` after each one with
    the figures to show beside the count (``loss=1.2``). In lines mode a line comes every
    tenth of the task, or with ``tenths=False`` once, when it ends."""

    def __init__(self, total: int, tag: str, log: Callable[[str], None], unit: str = "it",
                 start: int = 0, tenths: bool = True):
        self.total, self.tag, self.log, self.unit = total, tag, log, unit
        self.done = start
        self.start = start
        self.t0 = time.perf_counter()
        self.tenths = tenths
        self.mode = _chosen()
        self.bar = None
        if self.mode == "bar":
            # text bars everywhere: in a notebook tqdm's widget bar is saved as its first
            # state ("prep: 0%"), a text bar as its last
            from tqdm.std import tqdm
            # a terminal that reports no size (a new pseudo-terminal, some CI runners and
            # serial consoles) gets 0 x 0, and tqdm hides a bar outside the screen's rows:
            # give it a fixed size instead
            known = _terminal_width() > 0
            self.bar = tqdm(total=total, initial=start, desc=tag, unit=unit, leave=True,
                            dynamic_ncols=known, ncols=None if known else FALLBACK_COLUMNS,
                            nrows=None if known else FALLBACK_ROWS, file=sys.stderr)

    def update(self, n: int = 1, **figures) -> None:
        before = self.done
        self.done += n
        text = "  ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}"
                         for k, v in figures.items())
        if self.bar is not None:
            self.bar.update(n)
            if figures:
                self.bar.set_postfix_str(text, refresh=False)
            return
        if self.mode != "lines":
            return
        ended = before < self.total <= self.done
        tenth = (self.tenths and 0 < self.done < self.total
                 and 10 * self.done // self.total > 10 * before // self.total)
        if ended or tenth:
            self.log(self.line(text))

    def line(self, figures: str = "") -> str:
        """``[tag] done/total  figures  (elapsed s, rate/s, ETA s)``."""
        spent = time.perf_counter() - self.t0
        rate = (self.done - self.start) / spent if spent > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        eta = f", {left:.0f} s left" if self.done < self.total and rate > 0 else ""
        return (f"[{self.tag}] {self.unit} {self.done}/{self.total}"
                + (f"  {figures}" if figures else "") + f"  ({spent:.0f} s, "
                f"{rate:.3g} {self.unit}/s{eta})")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
