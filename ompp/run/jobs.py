"""Running many videos at once: local worker processes, or tasks on a Ray cluster.

One task is one video, given as a picklable function and its arguments; each runs with its
own work folder and ``threads`` torch threads (one by default: on a CPU, one process per
core with one thread each is the fastest use of the machine, and a fit with the same seed
and one thread gives the same result in any process). A task that fails is reported with
its error in one line and the others finish; rerunning resumes each video from its work
folder.

Ray is optional (``pip install -e '.[ray]'``): ``ray_address`` is passed to ``ray.init``
("auto" or "ray://host:10001" for a running cluster), or "local" starts a Ray instance on
this machine with ``jobs`` CPUs.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import signal
import threading
import time
import traceback
from dataclasses import dataclass, field
from typing import Any, Callable

from ompp.common.checks import resource_count
from ompp.common.errors import OmppInputError, one_line_warnings


@dataclass(frozen=True)
class Task:
    """``fn(*args, **kwargs)`` for the video ``name``."""

    name: str
    fn: Callable
    args: tuple = ()
    kwargs: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Outcome:
    name: str
    value: Any = None
    error: str | None = None
    """One line: the exception's type and message (None when the task succeeded)."""
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return self.error is None


class PrefixLog:
    """A picklable log function that prints each line after a prefix (the video's name),
    so that the lines of parallel workers can be told apart."""

    def __init__(self, prefix: str):
        self.prefix = prefix

    def __call__(self, msg: str) -> None:
        print(f"[{self.prefix}] {msg}", flush=True)


_INTERRUPTED = threading.Event()
"""Set in a worker when a task ended on a signal (the fit saved its checkpoint first)."""

PARENT_GRACE_S = 60.0
"""A worker whose parent died gets SIGTERM (a fit then saves at the end of its step) and
exits at most this long after, instead of fitting the tasks still queued to it."""


def _watch_parent(parent: int) -> None:
    """Worker initializer: a daemon thread that ends this worker when ``parent`` is gone
    (killed with ``kill -9``, say), which the pool itself never notices."""
    def watch():
        while os.getppid() == parent:
            time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGTERM)
        _INTERRUPTED.wait(PARENT_GRACE_S)
        os._exit(1)
    threading.Thread(target=watch, daemon=True).start()


def _run_one(task: Task, threads: int | None) -> Outcome:
    """Run one task, its exceptions caught (so that a worker pool goes on)."""
    import torch
    if threads:
        torch.set_num_threads(threads)
    from ompp.common.progress import progress_mode
    t0 = time.perf_counter()
    try:
        # bars of tasks side by side would garble each other; warnings in the CLI's one line
        with progress_mode("lines"), one_line_warnings():
            value = task.fn(*task.args, **task.kwargs)
    except KeyboardInterrupt:
        _INTERRUPTED.set()
        raise
    except BaseException as e:  # noqa: BLE001 - every failure is reported, none is lost
        # bad input is the user's to fix; anything else also says where it happened
        last = [] if isinstance(e, OmppInputError) else traceback.extract_tb(e.__traceback__)[-1:]
        where = f" ({last[0].filename.rsplit('/', 1)[-1]}:{last[0].lineno})" if last else ""
        return Outcome(task.name, error=f"{type(e).__name__}: {e}{where}",
                       seconds=time.perf_counter() - t0)
    return Outcome(task.name, value, seconds=time.perf_counter() - t0)


def run_tasks(tasks: list[Task], jobs: int = 1, threads: int | None = 1,
              ray_address: str | None = None, log: Callable[[str], None] = print
              ) -> list[Outcome]:
    """Run every task and return their outcomes in the order given.

    jobs: worker processes (1: in this process, one after another); threads: torch threads
    per task (None: leave the process's setting); ray_address: run the tasks on Ray instead.
    """
    jobs = resource_count(jobs, "--jobs", say=log)
    if threads is not None:
        threads = resource_count(threads, "--threads", say=log)
    names = [t.name for t in tasks]
    if len(set(names)) != len(names):
        raise OmppInputError(f"two videos share a name (their work folders would collide): "
                             f"{sorted(n for n in set(names) if names.count(n) > 1)}")

    def report(o: Outcome) -> Outcome:
        log(f"[jobs] {o.name}: " + ("done" if o.ok else f"FAILED: {o.error}")
            + f" ({o.seconds:.0f} s)")
        return o

    if ray_address is not None:
        return _run_ray(tasks, jobs, threads, ray_address, report)
    if jobs == 1:
        return [report(_run_one(t, threads)) for t in tasks]
    return _run_processes(tasks, jobs, threads, report)


WORKER_EXIT_GRACE_S = 120.0
"""After Ctrl-C, how long the parent waits for its workers to save their checkpoints."""


def _child(task: Task, threads: int | None, parent: int, conn) -> None:
    """A worker process: one task, its outcome sent back through ``conn``."""
    _watch_parent(parent)
    try:
        outcome = _run_one(task, threads)
    except KeyboardInterrupt:
        outcome = Outcome(task.name, error="interrupted (checkpoint saved: rerun to resume)")
    conn.send(outcome)
    conn.close()


def _run_processes(tasks: list[Task], jobs: int, threads: int | None, report
                   ) -> list[Outcome]:
    """Each task in a process of its own, at most ``jobs`` at a time: a worker that dies
    (kill -9, out of memory) costs its own video only, where a shared pool would break and
    fail every video still queued."""
    # spawn, not fork: a forked torch (its thread pools, an open recording) is not safe
    ctx = multiprocessing.get_context("spawn")
    out: dict[str, Outcome] = {}
    queue = list(tasks)
    running: dict[int, tuple[Task, Any, Any, float]] = {}   # sentinel -> task, process, pipe

    def start(task: Task) -> None:
        mine, theirs = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_child, args=(task, threads, os.getpid(), theirs),
                           name=f"ompp-{task.name}")
        proc.start()
        theirs.close()
        running[proc.sentinel] = (task, proc, mine, time.perf_counter())

    def finish(sentinel: int) -> None:
        task, proc, pipe, t0 = running.pop(sentinel)
        outcome = None
        try:
            if pipe.poll():
                outcome = pipe.recv()
        except (EOFError, OSError):
            outcome = None
        proc.join()
        pipe.close()
        if outcome is None:
            code = proc.exitcode
            why = (f"killed by signal {-code}" if code is not None and code < 0
                   else f"exit status {code}")
            outcome = Outcome(task.name, error=f"worker process died ({why}); rerun to "
                              "resume it from its work folder",
                              seconds=time.perf_counter() - t0)
        out[task.name] = report(outcome)

    try:
        while queue or running:
            while queue and len(running) < jobs:
                start(queue.pop(0))
            for sentinel in multiprocessing.connection.wait(list(running)):
                finish(sentinel)
    except KeyboardInterrupt:
        # the workers got the same Ctrl-C: let them save their fits before leaving
        deadline = time.monotonic() + WORKER_EXIT_GRACE_S
        for task, proc, pipe, _ in list(running.values()):
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.terminate()
        raise
    return [out[t.name] for t in tasks]


def _run_ray(tasks, jobs, threads, address, report) -> list[Outcome]:
    try:
        import ray
    except ImportError:
        raise OmppInputError("--ray needs Ray: pip install -e '.[ray]'") from None
    started = False
    if not ray.is_initialized():
        if address == "local":
            ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False)
        else:
            try:
                ray.init(address=address, include_dashboard=False, log_to_driver=False)
            except (ConnectionError, ValueError, RuntimeError) as e:
                raise OmppInputError(f"--ray {address!r}: no Ray cluster there ({e})") from None
        started = True
    try:
        remote = ray.remote(num_cpus=threads or 1, max_retries=0)(_run_one)
        refs = [(t.name, remote.remote(t, threads)) for t in tasks]
        outs = []
        for name, ref in refs:
            try:
                outs.append(report(ray.get(ref)))
            except ray.exceptions.RayError as e:   # the worker itself died
                outs.append(report(Outcome(name, error=f"Ray task failed: {str(e)[:200]}")))
        return outs
    finally:
        if started:
            ray.shutdown()
