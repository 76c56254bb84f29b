"""``ompp view``: recordings opened in the Rerun viewer, native or on the web."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from ompp.cli.settings import log
from ompp.common.errors import OmppInputError

RRD_MAGIC = b"RRF"
"""How every .rrd file starts (then the format's version digit)."""


def cmd_view(args) -> int:
    """Open recordings in the Rerun viewer (native, or the web viewer with --web); several
    open side by side in its recording list, to compare runs."""
    paths = [Path(a) for a in args.paths]
    for p in paths:
        if p.suffix != ".rrd" or not p.is_file():
            raise OmppInputError(f"{str(p)!r}: expected an existing .rrd recording")
        with open(p, "rb") as f:
            head = f.read(len(RRD_MAGIC))
        if not head:
            raise OmppInputError(f"recording {str(p)!r} is empty: its run was stopped before "
                                 "it wrote anything")
        if head != RRD_MAGIC:
            raise OmppInputError(f"recording {str(p)!r} is not a Rerun recording: expected a "
                                 f"file starting with {RRD_MAGIC!r}, found {head!r}")
    if not args.web and sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise OmppInputError("no display here (DISPLAY and WAYLAND_DISPLAY are unset): use "
                             f"`ompp view --web {' '.join(map(str, paths))}` and open the "
                             "address it prints in a browser")
    exe = rerun_executable()
    # the viewer's own default binds every interface (0.0.0.0): here only what is asked
    cmd = [exe, *map(str, paths), "--bind", args.bind] + (["--serve-web"] if args.web else [])
    return run_viewer(cmd, viewer_env())


def viewer_env() -> dict[str, str]:
    """The viewer's environment: Rerun's usage analytics (and the banner that announces
    them) stay off unless the user has made a choice of their own in Rerun's config
    (``rerun analytics enable``); that choice is kept."""
    import json
    env = dict(os.environ)
    config = Path(env.get("XDG_CONFIG_HOME") or Path.home() / ".config")
    if (config / "rerun" / "analytics.json").is_file():
        return env
    from ompp.evaluation.datasets import user_data
    ours = user_data().parent / "rerun-config"
    (ours / "rerun").mkdir(parents=True, exist_ok=True)
    (ours / "rerun" / "analytics.json").write_text(json.dumps({
        "analytics_enabled": False, "analytics_id": "ompp-off", "metadata": {},
        "config_file_path": str(ours / "rerun" / "analytics.json"),
        "data_dir_path": str(ours / "analytics")}))
    env["XDG_CONFIG_HOME"] = str(ours)
    return env


def run_viewer(cmd: list[str], env: dict[str, str]) -> int:
    """Run the viewer until it exits, or until this process is stopped (Ctrl-C, SIGTERM):
    then the viewer and the server it started are stopped too, not left listening."""
    import contextlib
    import signal
    import subprocess

    def stop(signum, frame):
        raise KeyboardInterrupt
    def signal_all(sig):
        # ``rerun`` on PATH is a Python wrapper that starts the real viewer as its own
        # child: the whole group must go, or the server keeps listening
        if os.name == "posix":
            with contextlib.suppress(ProcessLookupError):
                os.killpg(child.pid, sig)
        else:
            child.send_signal(sig)

    previous = signal.signal(signal.SIGTERM, stop)
    child = subprocess.Popen(cmd, env=env, start_new_session=os.name == "posix")
    try:
        return child.wait()
    except KeyboardInterrupt:
        signal_all(signal.SIGTERM)
        try:
            child.wait(timeout=5)
        except subprocess.TimeoutExpired:
            signal_all(signal.SIGKILL)
            child.wait()
        log("[view] viewer stopped")
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)


def rerun_executable() -> str:
    """The ``rerun`` viewer that came with this interpreter's rerun-sdk (beside
    ``sys.executable``, so an inactive virtual environment still finds its own), else the
    one on PATH."""
    import shutil
    here = Path(sys.executable).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    if here.is_file() and os.access(here, os.X_OK):
        return str(here)
    exe = shutil.which("rerun")
    if exe is None:
        raise OmppInputError("the rerun viewer was found neither beside "
                             f"{sys.executable} nor on PATH (it comes with rerun-sdk)")
    return exe
