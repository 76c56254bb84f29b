"""Writing results safely: every output is checked before any work and written whole or
not at all.

A result is written to a temporary file beside its destination and renamed over it, so a
failure while writing (disk full, a kill) leaves the previous good file in place rather
than one that does not open. ``os.replace`` is atomic within one file system, which the
same folder guarantees.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from pathlib import Path
from typing import Iterator

from ompp.common.errors import OmppInputError


def writable(folder: Path) -> bool:
    """Whether a file can be made in ``folder``, by trying (permission bits say nothing
    for root, or for read-only and special file systems)."""
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".ompp-probe-"):
            return True
    except OSError:
        return False


def _check_writable_above(folder: Path, p: Path, what: str) -> None:
    """OmppInputError unless the nearest existing folder at or above ``folder`` (where
    ``p`` will be made) is a folder that can be written."""
    parent = folder
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise OmppInputError(f"{what} {str(p)!r} lies under {str(parent)!r}, which is a file")
    if not writable(parent):
        raise OmppInputError(f"{what} {str(p)!r}: cannot write in {str(parent)!r}")


def check_output(path: str | Path, what: str, suffix: str | None = None) -> Path:
    """``path`` as a Path when a file can be written there, else OmppInputError naming why:
    the path is a folder, lies under a file, or its folder is not writable. ``suffix``
    (".npz") is the ending expected. Missing folders are fine: they are made on writing."""
    p = Path(path)
    if suffix is not None and p.suffix != suffix:
        raise OmppInputError(f"{what} {str(p)!r}: expected a file ending in {suffix}")
    _check_name_lengths(p, what)   # first: asking about a too long name raises OSError
    if p.is_dir():
        raise OmppInputError(f"{what} {str(p)!r} is a folder: expected a file path")
    _check_writable_above(p.parent, p, what)
    if p.exists() and not os.access(p, os.W_OK):
        # a read-only file could still be renamed over, but the user marked it as kept
        raise OmppInputError(f"{what} {str(p)!r} exists and is read-only")
    return p


def _same(a: Path, b: Path) -> bool:
    if a.exists() and b.exists():
        return os.path.samefile(a, b)   # links and other spellings of one file
    return a.resolve() == b.resolve()


def refuse_overwriting(outputs: dict[str, Path | None], inputs: dict[str, Path | None]) -> None:
    """OmppInputError when an output (by flag: ``{"--overlay": path}``) would replace one of
    the ``inputs`` (``{"the input video": path}``) or another output: checked before any
    work, since the run would destroy what it reads."""
    outs = [(k, Path(v)) for k, v in outputs.items() if v is not None]
    ins = [(k, Path(v)) for k, v in inputs.items() if v is not None]
    for i, (flag, out) in enumerate(outs):
        for what, src in ins:
            if _same(out, src):
                raise OmppInputError(f"{flag} {str(out)!r} is {what}: an output must not "
                                     "replace an input; give another path")
        for other, path in outs[i + 1:]:
            if _same(out, path):
                raise OmppInputError(f"{flag} and {other} both name {str(out)!r}: expected "
                                     "one path per output")


def check_work_folder(path: str | Path, what: str = "work folder") -> Path:
    """A folder ompp writes into (a work folder; ``what`` names it otherwise, as
    ``"--out"``) must be (or become) a folder: OmppInputError when it is a file or lies
    under one, or cannot be written."""
    p = Path(path)
    _check_name_lengths(p / "x", what)
    if p.exists() and not p.is_dir():
        raise OmppInputError(f"{what} {str(p)!r} is a file: expected a folder")
    _check_writable_above(p, p, what)
    return p


TEMP_STEM_CHARS = 64
"""Characters of an output's name kept in its temporary name; the rest is a hash, so a
legal long name never gives an illegal temporary one."""


def temporary_beside(path: Path) -> Path:
    """A hidden name in the same folder that keeps the suffix (writers such as ``np.savez``
    and OpenCV's choose their format by it), no longer than the name itself allows."""
    stem = path.stem
    if len(stem) > TEMP_STEM_CHARS:
        stem = stem[:TEMP_STEM_CHARS] + "-" + hashlib.sha1(path.name.encode()).hexdigest()[:8]
    return path.with_name(f".{stem}.{os.getpid()}.tmp{path.suffix}")


def _check_name_lengths(p: Path, what: str) -> None:
    """OmppInputError when ``p``'s name, or a folder to be made above it, is longer than
    its file system allows (found now, not after the fit)."""
    parent = p.parent
    while not parent.exists():
        parent = parent.parent
    try:
        limit = os.pathconf(parent, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    for part in (p.relative_to(parent).parts if p.is_absolute() == parent.is_absolute()
                 else (p.name,)):
        if len(os.fsencode(part)) > limit:
            raise OmppInputError(f"{what} {str(p)!r}: the name {part[:40]!r}... is "
                                 f"{len(os.fsencode(part))} bytes long; this file system "
                                 f"allows {limit}")


@contextlib.contextmanager
def atomic_output(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path``, on any error it is
    removed and ``path`` is left as it was."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_beside(p)
    try:
        yield tmp
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` whole or not at all."""
    with atomic_output(path) as tmp:
        tmp.write_text(text)


class TracksWriter:
    """``ompp track``'s ``.npz`` (tracks, occluded, queries) written while tracking: the
    tracks go to the file chunk by chunk, so that dense tracking of every pixel never holds
    them all in memory (the occlusion, a byte per point and frame, an eighth of the tracks'
    size, is kept until ``close``). Written to a temporary file beside ``path`` and renamed
    over it on ``close``; ``abort`` removes it. ``np.load`` reads the result as usual."""

    def __init__(self, path: str | Path, n_queries: int, n_frames: int, keep=()):
        """``keep``: indices of queries whose tracks stay in memory as well (``kept``), for
        an overlay video of a sample of them."""
        import zipfile

        import numpy as np
        self.keep = np.asarray(keep, int)
        self.kept = np.zeros((len(self.keep), n_frames, 2), np.float32)
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = temporary_beside(self.path)
        self.shape = (n_queries, n_frames, 2)
        self.occluded = np.zeros((n_queries, n_frames), bool)
        # float16: two bytes per point and frame, a quarter of the tracks' size
        self.confidence = np.ones((n_queries, n_frames), np.float16)
        self.done = 0
        self.zip = zipfile.ZipFile(self.tmp, "w", zipfile.ZIP_STORED, allowZip64=True)
        self.member = self.zip.open("tracks.npy", "w", force_zip64=True)
        np.lib.format.write_array_header_1_0(self.member, dict(
            descr=np.lib.format.dtype_to_descr(np.dtype(np.float32)), fortran_order=False,
            shape=self.shape))

    def add(self, tracks, occluded, confidence=None) -> None:
        """The next (q, T, 2) tracks, (q, T) occlusion and (q, T) confidence (None: 1), in
        query order."""
        import numpy as np
        q = len(tracks)
        if tuple(np.shape(tracks))[1:] != self.shape[1:] or self.done + q > self.shape[0]:
            raise ValueError(f"tracks chunk of shape {np.shape(tracks)} does not fit "
                             f"{self.shape} after {self.done} queries")
        self.member.write(np.ascontiguousarray(tracks, np.float32).tobytes())
        self.occluded[self.done:self.done + q] = occluded
        if confidence is not None:
            self.confidence[self.done:self.done + q] = confidence
        mine = (self.keep >= self.done) & (self.keep < self.done + q)
        self.kept[mine] = np.asarray(tracks)[self.keep[mine] - self.done]
        self.done += q

    def close(self, queries, **extra) -> Path:
        """Write the remaining arrays and rename the file over ``path``."""
        import numpy as np
        if self.done != self.shape[0]:
            self.abort()
            raise ValueError(f"{self.done} of {self.shape[0]} queries' tracks were written")
        self.member.close()
        for name, value in dict(occluded=self.occluded, queries=np.asarray(queries),
                                confidence=self.confidence,
                                **extra).items():
            with self.zip.open(f"{name}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)
        self.zip.close()
        os.replace(self.tmp, self.path)
        return self.path

    def abort(self) -> None:
        with contextlib.suppress(Exception):
            self.member.close()
        with contextlib.suppress(Exception):
            self.zip.close()
        with contextlib.suppress(FileNotFoundError):
            self.tmp.unlink()
