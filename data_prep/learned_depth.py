"""Metric depth priors from Hugging Face transformers models in a local folder:
ZoeDepth (``ZoeDepthForDepthEstimation``, the release's prior) and Depth Anything
(``DepthAnythingForDepthEstimation``, metric checkpoints).

The folder is what ``save_pretrained`` writes for the model and its image processor
(``config.json``, weights, ``preprocessor_config.json``), so preprocessing is the one the
checkpoint was trained with. Nothing is fetched from the hub.
"""

from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from data_prep.weights import pretrained_folder, transformers_offline
from ompp.errors import OmppInputError

DEPTH_MODELS = {"zoedepth": "ZoeDepthForDepthEstimation",
                "depth-anything": "DepthAnythingForDepthEstimation"}
MODEL_TYPES = {"zoedepth": "zoedepth", "depth-anything": "depth_anything"}
FLAG = "--depth-weights"


class DepthModel:
    """A loaded depth estimator and its image processor."""

    def __init__(self, kind: str, path: str | Path | None, device: str | torch.device = "cpu"):
        if kind not in DEPTH_MODELS:
            raise OmppInputError(f"depth model: expected one of {sorted(DEPTH_MODELS)}, "
                                 f"got {kind!r}")
        folder = pretrained_folder(path, f"{kind} depth", FLAG, MODEL_TYPES[kind])
        tf = transformers_offline()
        if not (folder / "preprocessor_config.json").is_file():
            raise OmppInputError(f"{kind} depth: expected preprocessor_config.json in {folder} "
                                 "(save the image processor beside the model)")
        try:
            self.model = getattr(tf, DEPTH_MODELS[kind]).from_pretrained(
                folder, local_files_only=True).eval().to(device)
            self.processor = tf.AutoImageProcessor.from_pretrained(folder, local_files_only=True)
        except (OSError, ValueError) as e:
            raise OmppInputError(f"{kind} depth: {folder} does not hold a "
                                 f"{DEPTH_MODELS[kind]} ({type(e).__name__}: {e})") from e
        self.kind = kind
        self.device = torch.device(device)

    @torch.inference_mode()
    def __call__(self, frame: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 RGB -> (H, W) float32 metric depth (positive)."""
        if frame.ndim != 3 or frame.shape[2] != 3:
            raise OmppInputError(f"depth model: expected an (H, W, 3) frame, got {frame.shape}")
        h, w = frame.shape[:2]
        inputs = self.processor(images=np.array(frame), return_tensors="pt").to(self.device)
        out = self.model(**inputs)
        post = getattr(self.processor, "post_process_depth_estimation", None)
        if post is not None:
            # removes the padding ZoeDepth's processor adds, and resizes to the frame
            takes_sizes = "source_sizes" in inspect.signature(post).parameters
            kw = {"source_sizes": [(h, w)]} if takes_sizes else {}
            depth = post(out, target_sizes=[(h, w)], **kw)[0]["predicted_depth"]
        else:
            depth = F.interpolate(out.predicted_depth[:, None], size=(h, w), mode="bilinear",
                                  align_corners=False)[0, 0]
        depth = depth.float().cpu().numpy().reshape(h, w)
        return np.maximum(depth, 1e-3).astype(np.float32)
