"""One run per work folder, and no empty folder left by a failed run.

Two runs writing the same work folder would overwrite each other's stages and checkpoints
(and trip over each other's temporary files). A run holds ``LOCK_NAME`` in the folder,
created exclusively, holding its pid; a second run is refused with the owner named. A lock
whose process is gone (a killed run) is taken over with a note.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from pathlib import Path
from typing import Callable, Iterator

from ompp.errors import OmppInputError
from ompp.outputs import check_work_folder

LOCK_NAME = ".ompp.lock"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's process
    return True


def _empty_tree(p: Path) -> bool:
    return all(c.is_dir() and _empty_tree(c) for c in p.iterdir())


@contextlib.contextmanager
def work_folder(path: str | Path, log: Callable[[str], None] = print) -> Iterator[Path]:
    """Hold the work folder at ``path`` (made if missing) for one run. On failure a folder
    that this run made and that holds nothing but empty folders is removed again."""
    p = check_work_folder(path)
    made = not p.exists()
    p.mkdir(parents=True, exist_ok=True)
    lock = p / LOCK_NAME
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            break
        except FileExistsError:
            try:
                owner = int(lock.read_text().strip() or 0)
            except (OSError, ValueError):
                owner = 0
            if owner and owner != os.getpid() and _alive(owner):
                raise OmppInputError(f"work folder {str(p)!r} is in use by process {owner}: "
                                     "wait for that run to end, or give another --work")
            log(f"[work] taking over the lock of an ended run (pid {owner or '?'}) in {p}")
            lock.unlink(missing_ok=True)
    else:
        raise OmppInputError(f"work folder {str(p)!r}: could not take its lock {LOCK_NAME}")
    with os.fdopen(fd, "w") as f:
        f.write(str(os.getpid()))
    ok = False
    try:
        yield p
        ok = True
    finally:
        lock.unlink(missing_ok=True)
        if not ok and made and p.exists() and _empty_tree(p):
            shutil.rmtree(p, ignore_errors=True)
