"""Stopping a fit on a step boundary: Ctrl-C and SIGTERM ask for it, the loop checks the
request after each step and saves a checkpoint before it stops."""

from __future__ import annotations

import contextlib
import signal
import threading


@contextlib.contextmanager
def stop_requests():
    """SIGINT and SIGTERM set a flag that the loop checks between steps, so that the fit
    stops on a step boundary with a checkpoint; a second signal stops at once. Only the
    main thread can take signals: elsewhere the flag stays unset."""
    flag = {"stop": None}
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum, frame):
        if flag["stop"] is not None:
            raise KeyboardInterrupt
        flag["stop"] = signal.Signals(signum).name

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield flag
    finally:
        for s, h in old.items():
            signal.signal(s, h)
