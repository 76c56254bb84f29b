"""The ``ompp`` command line: demo, track, track-many, eval, data, settings, view. Bad
input ends with a one-line error; ``main`` maps each kind of failure to its exit status."""

from __future__ import annotations

import errno
import os
import sys

from ompp.cli.evaluate import cmd_data, cmd_eval, cmd_settings
from ompp.cli.parser import parser
from ompp.cli.settings import build_config, parse_settings
from ompp.cli.track import cmd_demo, cmd_track, cmd_track_many
from ompp.cli.view import cmd_view
from ompp.common.checks import resource_count
from ompp.common.errors import FitError, FitInterrupted, OmppInputError, one_line_warnings

__all__ = ["main", "parser", "build_config", "parse_settings", "os_error_advice"]


OMP_SPIN_COUNT = "30000"
"""GOMP_SPINCOUNT for runs of the CLI that do not set it: torch's idle OpenMP threads spin
this long (a few tens of microseconds) before they sleep, instead of GNU OpenMP's default,
during which an idle worker holds a core that the training step's compiled kernels use for
their second thread (the 98k-point step with 2 threads: 1.0 s at the default, 0.77 s)."""


def main(argv: list[str] | None = None) -> int:
    # before torch is imported, which reads it once (and worker processes inherit it)
    os.environ.setdefault("GOMP_SPINCOUNT", OMP_SPIN_COUNT)
    try:
        args = parser().parse_args(argv)
    except SystemExit as e:   # bad arguments (one line printed) or --help
        return int(e.code or 0)
    try:
        _check_resources(args)
        with one_line_warnings():
            return {"demo": cmd_demo, "track": cmd_track, "eval": cmd_eval, "data": cmd_data,
                    "settings": cmd_settings,
                    "track-many": cmd_track_many, "view": cmd_view}[args.command](args)
    except OmppInputError as e:
        print(f"ompp: error: {e}", file=sys.stderr)
        return 2
    except FitInterrupted as e:
        print(f"ompp: interrupted: {e}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("ompp: interrupted; finished preparation stages are kept: rerun the same "
              "command to resume", file=sys.stderr)
        return 130
    except FitError as e:
        print(f"ompp: error: the fit failed: {e}", file=sys.stderr)
        return 1
    except OSError as e:
        # disk full, a folder gone, permissions changed while running
        print(f"ompp: error: {os_error_advice(e)}", file=sys.stderr)
        return 1


def _check_resources(args) -> None:
    """--threads and --jobs against this machine (``ompp.common.checks.resource_count``:
    far more than its cores is cut to them, in one line), then torch's thread count."""
    def warn(message: str) -> None:
        print(message, file=sys.stderr)
    for flag in ("threads", "jobs"):
        if getattr(args, flag, None):
            setattr(args, flag, resource_count(getattr(args, flag), f"--{flag}", say=warn))
    if getattr(args, "threads", None):
        import torch
        torch.set_num_threads(args.threads)


def os_error_advice(e: OSError) -> str:
    """One line for a failed read or write during a run: what failed, where, and the advice
    that fits its cause (a full disk is not a file in the way)."""
    where = f" ({e.filename})" if e.filename else ""
    what = f"{e.strerror or e}{where}"
    kept = "finished stages and checkpoints are kept"
    if e.errno in (errno.ENOSPC, errno.EDQUOT):
        return f"{what}; {kept}: free the space and rerun to resume"
    if e.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return f"{what}; {kept}: make the folder writable (or give another path) and rerun"
    if e.errno in (errno.ENOTDIR, errno.EISDIR, errno.EEXIST):
        return (f"{what}: a path ompp writes is taken by a file where a folder belongs, or "
                f"the reverse; {kept}: move it and rerun")
    if e.errno == errno.ENOENT:
        return f"{what}: a file or folder went missing during the run; {kept}: rerun"
    return f"{what}; {kept}: rerun to resume"
