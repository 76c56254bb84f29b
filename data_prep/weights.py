"""Where learned models come from: a local path the user gives (checked at once), or the
released weights through their library's own cache, as every tracker users know loads them
(torchvision's RAFT through the torch hub cache, ``$TORCH_HOME``; DINOv2 and the depth
models through the Hugging Face cache, ``$HF_HOME``, by model id).

The cache is read first and nothing is fetched when it holds the model; only a model that
is not cached is downloaded, and not at all with ``HF_HUB_OFFLINE=1`` or ``OMPP_OFFLINE=1``.
A model that cannot be had is one ``OmppInputError`` line naming the file or model id, where
to put it, and the weight-free input that works without it.
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path

from ompp.common.checks import env_flag
from ompp.common.errors import OmppInputError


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


OFFLINE_ENV = ("OMPP_OFFLINE", "HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE")
"""Any of these set to 1 (true, yes, on) keeps every loader to its cache."""


def offline() -> bool:
    return any(env_flag(k, False) for k in OFFLINE_ENV)


def transformers_module():
    return optional_module("transformers", "this learned model",
                           "install it with pip install -e '.[learned]' (see environment.md)")


def is_model_id(ref: str) -> bool:
    """``org/name`` as the Hugging Face hub names models (not a path that exists)."""
    parts = str(ref).split("/")
    return (len(parts) == 2 and all(parts) and not str(ref).startswith((".", "~"))
            and not Path(str(ref)).exists())


def model_reference(ref: str | Path, what: str, flag: str, model_type: str | None = None
                    ) -> str:
    """A local model folder (checked as ``pretrained_folder``; returned absolute) or a hub
    model id (returned as it is, loaded later through the cache)."""
    if is_model_id(str(ref)):
        return str(ref)
    return str(pretrained_folder(ref, what, flag, model_type).resolve())


def _hub_cache() -> str:
    try:
        from huggingface_hub import constants
        return str(constants.HF_HUB_CACHE)
    except Exception:
        return "the Hugging Face cache"


def from_pretrained(loader, ref: str, what: str, flag: str, fallback: str,
                    model_type: str | None = None):
    """``loader.from_pretrained(ref)``: a folder, or a model id from the Hugging Face cache,
    fetched only when it is not cached and the hub is not switched off."""
    local = not is_model_id(ref)
    try:
        model = loader.from_pretrained(ref, local_files_only=True)
    except (OSError, ValueError) as e:
        if local:
            raise OmppInputError(f"{what}: {ref} does not hold a {loader.__name__} "
                                 f"({type(e).__name__}: {str(e).splitlines()[0]})") from e
        why = "the hub is switched off (HF_HUB_OFFLINE / OMPP_OFFLINE)" if offline() else None
        if why is None:
            try:
                model = loader.from_pretrained(ref)
            except (OSError, ValueError) as e2:
                why = f"it could not be fetched ({str(e2).splitlines()[0][:160]})"
        if why is not None:
            raise OmppInputError(
                f"{what}: model {ref} is not in {_hub_cache()} and {why}: run once with a "
                f"network, or `huggingface-cli download {ref}`, or give {flag} FOLDER (a "
                f"save_pretrained folder); {fallback} works without weights now") from e
    found = getattr(getattr(model, "config", None), "model_type", model_type)
    if model_type is not None and found != model_type:
        raise OmppInputError(f"{what}: expected a {model_type!r} model at {ref}, its config "
                             f"says {found!r}")
    return model
