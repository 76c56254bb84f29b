"""Learned models come from local weights only: checking the path a user gives, and keeping
Hugging Face loaders off the network.

Nothing here downloads. A missing or wrong path is an ``OmppInputError`` that says what
was expected, so a bad flag fails in the first second rather than after a stalled fetch.
"""

from __future__ import annotations

import importlib
import json
import os
from pathlib import Path

from ompp.errors import OmppInputError


def _given(path: str | Path | None, what: str, flag: str, folder: bool) -> Path:
    """The path as given, which must exist and be a folder (or a file)."""
    kind = "model folder" if folder else "weights file"
    if path is None or str(path) == "":
        raise OmppInputError(f"{what} needs local weights: give {flag} PATH (a {kind}); "
                             "nothing is downloaded")
    p = Path(path).expanduser()
    if not (p.is_dir() if folder else p.is_file()):
        found = "nothing" if not p.exists() else ("a file" if folder else "a folder")
        raise OmppInputError(f"{what}: expected a {kind} at {flag} {p}, found {found}")
    return p


def weights_file(path: str | Path | None, what: str, flag: str) -> Path:
    """``path`` must be an existing file (a state dict): returns it as a Path."""
    return _given(path, what, flag, folder=False)


def pretrained_folder(path: str | Path | None, what: str, flag: str,
                      model_type: str | None = None) -> Path:
    """``path`` must be a Hugging Face model folder (``config.json`` plus weights), of
    ``model_type`` when given (transformers would otherwise load a mismatched checkpoint
    into a randomly initialised model with only a warning)."""
    p = _given(path, what, flag, folder=True)
    if not (p / "config.json").is_file():
        raise OmppInputError(f"{what}: expected config.json in {p} (a folder saved by "
                             f"save_pretrained), found {sorted(f.name for f in p.iterdir())[:8]}")
    if model_type is not None:
        try:
            found = json.loads((p / "config.json").read_text()).get("model_type")
        except (OSError, ValueError) as e:
            raise OmppInputError(f"{what}: {p / 'config.json'} is not readable JSON ({e})") from e
        if found != model_type:
            raise OmppInputError(f"{what}: expected a {model_type!r} model in {p}, its "
                                 f"config.json says {found!r}")
    return p


def optional_module(name: str, what: str, install: str):
    """Import an optional dependency, or say how to install it."""
    try:
        return importlib.import_module(name)
    except Exception as e:  # ImportError, or a binary mismatch such as torchvision's nms
        raise OmppInputError(f"{what} needs the Python package {name!r}, which does not "
                             f"import here ({type(e).__name__}: {e}); {install}") from e


def transformers_offline():
    """Import transformers with the hub switched off (``HF_HUB_OFFLINE``), so that a mistake
    fails at once instead of stalling on a network that is not there."""
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
    return optional_module("transformers", "this learned model",
                           "install it with pip install -e '.[learned]' (see environment.md)")
