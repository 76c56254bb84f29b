"""RAFT optical flow (torchvision's ``raft_large`` / ``raft_small``) from a local state dict,
or, without one, torchvision's released weights through the torch hub cache.

torchvision is an optional dependency (``pip install -e '.[learned]'``, see environment.md);
this module imports it only when a RAFT model is loaded.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from data_prep.weights import OFFLINE_ENV, offline, optional_module, weights_file
from ompp.common.errors import OmppInputError

RAFT_VARIANTS = ("large", "small")
FLAG = "--flow-weights"
RAFT_MIN_SIDE = 128
"""RAFT's correlation pyramid needs frames of at least 128 pixels a side (16 feature cells
at stride 8); smaller frames are upscaled for the estimate."""


RELEASED = {"large": "Raft_Large_Weights", "small": "Raft_Small_Weights"}
RELEASED_WEIGHTS = "C_T_V2"
"""torchvision's weights trained on FlyingChairs and FlyingThings, the release's "things"
RAFT, loaded when no weights file is given."""


def released_weights(variant: str, of) -> Path:
    """The torch hub cache's copy of torchvision's released RAFT ``variant`` (``large`` for
    ``auto``), fetched there (with torchvision's checksum) when it is missing and the
    network is allowed; else one line saying what to download and where."""
    variant = "large" if variant == "auto" else variant
    url = getattr(getattr(of, RELEASED[variant]), RELEASED_WEIGHTS).url
    path = Path(torch.hub.get_dir()) / "checkpoints" / Path(url).name
    if path.is_file():
        return path
    why = f"the network is switched off ({' / '.join(OFFLINE_ENV)})" if offline() else None
    if why is None:
        try:
            torch.hub.load_state_dict_from_url(url, map_location="cpu", check_hash=True,
                                               progress=False)
        except Exception as e:  # URLError, a refused or cut download, a wrong checksum
            why = f"it could not be fetched ({type(e).__name__}: {str(e)[:120]})"
    if why is not None or not path.is_file():
        raise OmppInputError(f"RAFT flow: torchvision's released raft_{variant} weights are not "
                             f"in the torch hub cache ({path}) and {why}: download {url} to "
                             f"that path, or give {FLAG} FILE; --flow dis works without "
                             "weights now")
    return path


def load_raft(path: str | Path | None, variant: str = "auto", device: str | torch.device = "cpu"):
    """A torchvision RAFT in eval mode with the weights of the state-dict file ``path``, or
    (None) torchvision's released weights from the torch hub cache (``released_weights``).

    ``variant`` is ``large``, ``small`` or ``auto`` (whichever architecture the file fits).
    The file holds ``model.state_dict()``, as ``torch.save`` writes it (torchvision's own
    ``Raft_Large_Weights`` files are of this kind)."""
    if variant not in RAFT_VARIANTS + ("auto",):
        raise OmppInputError(f"RAFT variant: expected one of large, small, auto, got {variant!r}")
    of = optional_module("torchvision.models.optical_flow", "RAFT flow",
                         "install torchvision with pip install -e '.[learned]' (environment.md)")
    p = weights_file(path, "RAFT flow", FLAG) if path else released_weights(variant, of)
    try:
        state = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as e:
        raise OmppInputError(f"RAFT flow: expected a torch state-dict file at {FLAG} {p}, "
                             f"could not read it ({type(e).__name__}: {e})") from e
    if not isinstance(state, dict):
        raise OmppInputError(f"RAFT flow: expected a state dict in {p}, found "
                             f"{type(state).__name__}")
    tried = []
    for v in (RAFT_VARIANTS if variant == "auto" else (variant,)):
        model = getattr(of, f"raft_{v}")(weights=None, progress=False)
        try:
            model.load_state_dict(state)
        except RuntimeError as e:
            tried.append(f"raft_{v}: {str(e).splitlines()[0]}")
            continue
        return model.eval().to(device)
    raise OmppInputError(f"RAFT flow: the state dict in {p} fits no torchvision RAFT "
                         f"({'; '.join(tried)})")


def _to_tensor(frame: np.ndarray, device) -> torch.Tensor:
    """(H, W, 3) uint8 RGB -> (1, 3, H, W) float in [-1, 1], RAFT's input range."""
    t = torch.from_numpy(np.ascontiguousarray(frame)).to(device)
    return t.permute(2, 0, 1)[None].float() / 127.5 - 1.0


@torch.inference_mode()
def raft_flow(model, frame_a: np.ndarray, frame_b: np.ndarray, iterations: int = 20
              ) -> np.ndarray:
    """Flow from a to b, (H, W, 2) float32 (dx, dy) in pixels, for (H, W, 3) uint8 RGB frames.

    Frames are padded (edge replicated) to a multiple of 8, RAFT's stride, and the flow is
    cropped back; frames under ``RAFT_MIN_SIDE`` are upscaled and the flow scaled back, so
    any frame size works."""
    if frame_a.shape != frame_b.shape or frame_a.ndim != 3 or frame_a.shape[2] != 3:
        raise OmppInputError(f"RAFT flow: expected two (H, W, 3) frames of one size, got "
                             f"{frame_a.shape} and {frame_b.shape}")
    device = next(model.parameters()).device
    h0, w0 = frame_a.shape[:2]
    s = max(1.0, RAFT_MIN_SIDE / min(h0, w0))
    if s > 1.0:
        size = (int(np.ceil(w0 * s)), int(np.ceil(h0 * s)))
        frame_a, frame_b = (cv2.resize(f, size, interpolation=cv2.INTER_CUBIC)
                            for f in (frame_a, frame_b))
    h, w = frame_a.shape[:2]
    ph, pw = (-h) % 8, (-w) % 8
    a, b = (F.pad(_to_tensor(f, device), (0, pw, 0, ph), mode="replicate")
            for f in (frame_a, frame_b))
    flow = model(a, b, num_flow_updates=iterations)[-1][0, :, :h, :w]
    flow = flow.permute(1, 2, 0).float().cpu().numpy()
    if s > 1.0:
        sx, sy = w / w0, h / h0
        flow = cv2.resize(flow, (w0, h0), interpolation=cv2.INTER_AREA) / np.array([sx, sy])
    return flow.astype(np.float32)
