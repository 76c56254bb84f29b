"""Fetching the public data sets users evaluate on (``ompp data NAME``).

Each archive comes from the address its authors publish (``ARCHIVES``), is streamed to a
temporary file beside its destination, checked (the size the server announced, the
SHA-256 where one is pinned, the zip's own CRCs, the files it must hold) and only then
unpacked into the data folder (``ompp.evaluation.datasets.data_root``), where ``ompp eval NAME``
and the
notebooks look. Any address ``urllib`` opens works, ``file://`` included, which is how the
tests run it without a network.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import urllib.error
import urllib.request
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ompp.common.errors import OmppInputError
from ompp.common.progress import Progress
from ompp.evaluation.datasets import DATA_ENV, _data_env, data_root, user_data


@dataclass(frozen=True)
class Archive:
    """One downloadable data set."""

    url: str
    """Where its authors publish it."""
    files: tuple[str, ...]
    """Paths inside the zip (and, unpacked, under the data folder) that must be there."""
    sha256: str | None = None
    """Pinned checksum of the zip; None where its authors publish none (the computed one
    is then printed and written beside the files, so a later copy can be compared)."""
    licence: str = ""


ARCHIVES = {
    "tapvid-davis": Archive(
        "https://storage.googleapis.com/dm-tapnet/tapvid_davis.zip",
        ("tapvid_davis/tapvid_davis.pkl",),
        licence="TAP-Vid annotations CC BY 4.0; DAVIS videos under their owners' terms"),
    "tapvid-rgb-stacking": Archive(
        "https://storage.googleapis.com/dm-tapnet/tapvid_rgb_stacking.zip",
        ("tapvid_rgb_stacking/tapvid_rgb_stacking.pkl",),
        licence="TAP-Vid annotations and videos CC BY 4.0"),
}
"""Data sets ``ompp data`` fetches. TAP-Vid-Kinetics is not here: its authors publish the
annotations only, and the videos come from YouTube through their own script."""

CHUNK = 1 << 20


def archive(name: str) -> Archive:
    if name not in ARCHIVES:
        raise OmppInputError(f"unknown data set {name!r}: expected one of {sorted(ARCHIVES)}")
    return ARCHIVES[name]


def dataset_file(name: str, root: Path) -> Path:
    """Where the first file of data set ``name`` lies once unpacked under ``root``."""
    return root / archive(name).files[0]


def download_root() -> Path:
    """Where ``ompp data`` unpacks by default: ``$OMPP_DATA``, else the user cache folder
    (never the development machine's read-only shared folder)."""
    env = os.environ.get(DATA_ENV, "").strip()
    return _data_env(env) if env else user_data()


def locate(name: str) -> Path:
    """The main file of data set ``name`` where ``ompp data`` or the user put it (the data
    folder, then the user cache); an error saying how to fetch it when it is in neither."""
    roots = list(dict.fromkeys([data_root(), download_root()]))
    for root in roots:
        if dataset_file(name, root).is_file():
            return dataset_file(name, root)
    raise OmppInputError(f"data set {name} is not in {' or '.join(map(str, roots))} (expected "
                         f"{archive(name).files[0]} there); `ompp data {name}` fetches it")


def _fetch(url: str, dest: Path, log: Callable[[str], None]) -> str:
    """Stream ``url`` into ``dest``; returns its SHA-256. The bytes must add up to the size
    the server announced."""
    try:
        response = urllib.request.urlopen(url, timeout=60)
    except (urllib.error.URLError, OSError, ValueError) as e:
        reason = getattr(e, "reason", e)
        raise OmppInputError(f"could not fetch {url} ({reason})") from e
    digest = hashlib.sha256()
    with response:
        announced = response.headers.get("Content-Length")
        total = int(announced) if announced and announced.isdigit() else 0
        got = 0
        with open(dest, "wb") as f, Progress(max(1, -(-total // CHUNK)), "data", log,
                                             unit="MiB") as bar:
            while True:
                block = response.read(CHUNK)
                if not block:
                    break
                f.write(block)
                digest.update(block)
                got += len(block)
                bar.update(1)
    if total and got != total:
        raise OmppInputError(f"{url}: the download stopped at {got} of {total} bytes; run "
                             "the command again")
    return digest.hexdigest()


def download(name: str, root: str | Path, url: str | None = None, sha256: str | None = None,
             log: Callable[[str], None] = print) -> Path:
    """Fetch data set ``name`` (from ``url``, default its published address), check it and
    unpack it under ``root``; returns the path of its main file. A data set already there
    is kept. Offline or refused, the error says what to download and where to put it."""
    a = archive(name)
    root = Path(root)
    target = dataset_file(name, root)
    if all((root / f).is_file() for f in a.files):
        log(f"[data] {name}: already in {root}")
        return target
    url = url or a.url
    want = sha256 or a.sha256
    root.mkdir(parents=True, exist_ok=True)
    tmp = root / f".{name}.{os.getpid()}.zip.part"
    try:
        try:
            got = _fetch(url, tmp, log)
        except OmppInputError as e:
            raise OmppInputError(f"{e}: download {a.url} yourself and unzip it into {root} "
                                 f"(it holds {a.files[0]}), or rerun with --from FILE.zip") from e
        if want and got != want.lower():
            raise OmppInputError(f"{url}: SHA-256 {got}, expected {want}; the file is not "
                                 "the published one (or is damaged): nothing was unpacked")
        _unpack(tmp, root, a.files, url)
    finally:
        tmp.unlink(missing_ok=True)
    (target.parent / "SHA256SUMS").write_text(f"{got}  {Path(url).name}\n")
    if not want:
        log(f"[data] {name}: no checksum is published for it; SHA-256 of this copy {got} "
            f"(kept in {target.parent / 'SHA256SUMS'})")
    if a.licence:
        log(f"[data] {name}: {a.licence}")
    log(f"[data] {name}: {target}")
    return target


def from_file(name: str, zip_path: str | Path, root: str | Path,
              log: Callable[[str], None] = print) -> Path:
    """Unpack an archive the user downloaded by hand, with the same checks."""
    return download(name, root, url=Path(zip_path).resolve().as_uri(), log=log)


def _unpack(zip_path: Path, root: Path, files: tuple[str, ...], url: str) -> None:
    try:
        with zipfile.ZipFile(zip_path) as z:
            bad = z.testzip()
            if bad is not None:
                raise OmppInputError(f"{url}: {bad} in the archive fails its CRC check")
            names = set(z.namelist())
            missing = [f for f in files if f not in names]
            if missing:
                raise OmppInputError(f"{url}: the archive lacks {missing}; it holds "
                                     f"{sorted(names)[:5]}")
            for member in z.infolist():
                out = (root / member.filename).resolve()
                if root.resolve() not in out.parents and out != root.resolve():
                    raise OmppInputError(f"{url}: {member.filename!r} would unpack outside "
                                         f"{root}")
            for member in z.infolist():
                if member.is_dir():
                    continue
                out = root / member.filename
                out.parent.mkdir(parents=True, exist_ok=True)
                part = out.with_name(f".{out.name}.part")
                with z.open(member) as src, open(part, "wb") as dst:
                    shutil.copyfileobj(src, dst, CHUNK)
                os.replace(part, out)
    except zipfile.BadZipFile as e:
        raise OmppInputError(f"{url} is not a zip archive ({e})") from e
