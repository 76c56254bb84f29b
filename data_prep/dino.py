"""DINOv2 patch tokens (transformers ``Dinov2Model``, from a local folder or a hub model id
through the Hugging Face cache) as dense feature maps for the long-term match filters, at
any frame size.

The release feeds 480x854 frames, hard-coded. Here a frame is resized so that both sides are
multiples of the patch size, as near as possible to the working size scaled to
``max_side``, and the token grid is returned as an (h, w, C) map; the filters convert patch
positions to pixels of the frame, so the map's size is free.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

from data_prep.config import DINO_MODEL
from data_prep.weights import from_pretrained, model_reference, transformers_module
from ompp.common.errors import OmppInputError

FLAG = "--dino-weights"
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def token_grid(width: int, height: int, patch: int, max_side: int | None) -> tuple[int, int]:
    """(columns, rows) of patches for a frame: the frame scaled so its longer side is at most
    ``max_side`` (None: as is), each side rounded to a whole number of patches (at least 1)."""
    s = 1.0 if not max_side else min(1.0, max_side / max(width, height))
    return max(1, round(width * s / patch)), max(1, round(height * s / patch))


class DinoFeatures:
    """A loaded DINOv2 backbone: frames -> (h, w, C) float32 patch-token maps."""

    def __init__(self, path: str | Path | None, max_side: int | None = 854,
                 device: str | torch.device = "cpu"):
        ref = model_reference(path or DINO_MODEL, "DINOv2 matches", FLAG, "dinov2")
        tf = transformers_module()
        self.model = from_pretrained(tf.Dinov2Model, ref, "DINOv2 matches", FLAG,
                                     "--matches sift", "dinov2").eval().to(device)
        self.patch = int(self.model.config.patch_size)
        self.max_side = max_side
        self.device = torch.device(device)

    @torch.inference_mode()
    def __call__(self, frame: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 RGB -> (h, w, C) float32 final-norm patch tokens (the release's
        ``x_norm_patchtokens``; transformers applies that norm to ``last_hidden_state``)."""
        if frame.ndim != 3 or frame.shape[2] != 3:
            raise OmppInputError(f"DINOv2: expected an (H, W, 3) frame, got {frame.shape}")
        gw, gh = token_grid(frame.shape[1], frame.shape[0], self.patch, self.max_side)
        img = cv2.resize(frame, (gw * self.patch, gh * self.patch), interpolation=cv2.INTER_AREA)
        x = (img.astype(np.float32) / 255.0 - IMAGENET_MEAN) / IMAGENET_STD
        x = torch.from_numpy(x.transpose(2, 0, 1)[None].astype(np.float32)).to(self.device)
        tokens = self.model(pixel_values=x).last_hidden_state[0, 1:]  # drop the CLS token
        return tokens.reshape(gh, gw, -1).float().cpu().numpy()
