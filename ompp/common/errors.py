"""The one exception type for bad input: the CLI prints its message on one line; and what a
failed write really was."""

from __future__ import annotations

import contextlib
import errno
import shutil
import sys
import warnings
from pathlib import Path
from typing import Iterator


class OmppInputError(ValueError):
    """Raised when a public input is not what was expected; the message names both. Public
    as ``ompp.InputError``; the command line prints it as one line, ``ompp: error: ...``,
    and exits with status 2."""


InputError = OmppInputError
"""The public name of ``OmppInputError`` (``ompp.InputError``): one class, two names."""


class FitError(RuntimeError):
    """The optimisation cannot go on (e.g. the loss stays non-finite)."""


class FitInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during a fit, after its state was saved (or could not be)."""


LOW_SPACE_BYTES = 1 << 20
"""Free space below which a failed write is reported as a full disk."""


def failed_write(e: BaseException, path: str | Path) -> OSError:
    """The OSError behind a failed write of ``path``, with its errno and file name. Writers
    report a full disk in their own ways: ``torch.save``'s zip writer as a RuntimeError
    without errno, ``np.save`` as an OSError "6144 requested and 1984 written" without
    errno; the free space left tells a full disk from other failures."""
    if isinstance(e, OSError) and e.errno is not None:
        return e
    p = Path(path)
    try:
        free = shutil.disk_usage(p.parent).free
    except OSError:
        free = None
    if free is not None and free < LOW_SPACE_BYTES:
        return OSError(errno.ENOSPC, f"No space left on device ({free // 1024} KiB free)",
                       str(p))
    first = str(e).strip().splitlines()[-1] if str(e).strip() else type(e).__name__
    return OSError(errno.EIO, f"writing failed: {first[:160]}", str(p))


@contextlib.contextmanager
def one_line_warnings() -> Iterator[None]:
    """Within this block, warnings for the user (a damaged frame the decoder filled in,
    say) print as one line, ``ompp: warning: ...``, instead of Python's file, line and
    source: the command line's form, in its own process and in each worker's."""
    with warnings.catch_warnings():
        def show(message, category, filename, lineno, file=None, line=None):
            print(f"ompp: warning: {message}", file=sys.stderr)
        warnings.showwarning = show
        yield
