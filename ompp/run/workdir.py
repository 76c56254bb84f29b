"""One run per work folder, and no empty folder left by a failed run.

Two runs writing the same work folder would overwrite each other's stages and checkpoints
(and trip over each other's temporary files). A run holds an exclusive ``flock`` on
``LOCK_NAME`` in the folder, a file holding its pid; a second run is refused with the
owner and the lock file named. The kernel releases the lock when its process ends however
it ends (kill -9 included), so a killed run never blocks the folder, and a pid that was
given to another process since means nothing. The file of a run that was killed is left
behind with its pid; the next run takes it over with a note.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
from pathlib import Path
from typing import Callable, Iterator

from ompp.common.errors import OmppInputError
from ompp.common.outputs import check_work_folder

LOCK_NAME = ".ompp.lock"


def _empty_tree(p: Path) -> bool:
    return all(c.is_dir() and _empty_tree(c) for c in p.iterdir())


def _take_lock(lock: Path, log: Callable[[str], None]) -> int:
    """An open descriptor of ``lock`` holding its exclusive flock, with this pid written."""
    for _ in range(10):
        fd = os.open(lock, os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.read(fd, 64).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise OmppInputError(
                f"work folder {str(lock.parent)!r} is in use by process {owner} (it holds "
                f"the lock file {str(lock)!r}): wait for that run to end or give another "
                "--work") from None
        try:
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if not same:   # the file was removed by an ending run after we opened it
            os.close(fd)
            continue
        before = os.read(fd, 64).decode(errors="replace").strip()
        if before and before != str(os.getpid()):
            log(f"[work] taking over the lock of an ended run (pid {before}) in {lock.parent}")
        os.lseek(fd, 0, os.SEEK_SET)
        os.ftruncate(fd, 0)
        with contextlib.suppress(OSError):
            # the pid only names the owner; the flock is the lock, and a full disk (where
            # the fit can still finish) must not stop a run here
            os.write(fd, str(os.getpid()).encode())
        return fd
    raise OmppInputError(f"work folder {str(lock.parent)!r}: could not take its lock file "
                         f"{str(lock)!r}")


@contextlib.contextmanager
def work_folder(path: str | Path, log: Callable[[str], None] = print) -> Iterator[Path]:
    """Hold the work folder at ``path`` (made if missing) for one run. On failure a folder
    that this run made and that holds nothing but empty folders is removed again."""
    p = check_work_folder(path)
    made = not p.exists()
    p.mkdir(parents=True, exist_ok=True)
    lock = p / LOCK_NAME
    fd = _take_lock(lock, log)
    ok = False
    try:
        yield p
        ok = True
    finally:
        lock.unlink(missing_ok=True)   # before the lock is released: see _take_lock
        os.close(fd)
        if not ok and made and p.exists() and _empty_tree(p):
            shutil.rmtree(p, ignore_errors=True)
