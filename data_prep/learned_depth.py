"""Metric depth priors from Hugging Face transformers models: ZoeDepth
(``ZoeDepthForDepthEstimation``, the release's prior) and Depth Anything
(``DepthAnythingForDepthEstimation``, metric checkpoints).

A model is a local folder (what ``save_pretrained`` writes for the model and its image
processor: ``config.json``, weights, ``preprocessor_config.json``) or a hub model id loaded
through the Hugging Face cache (``data_prep.weights``), so preprocessing is the one the
checkpoint was trained with.
"""

from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from data_prep.config import DEPTH_MODEL_IDS
from data_prep.weights import from_pretrained, is_model_id, model_reference, transformers_module
from ompp.common.errors import OmppInputError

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
        what = f"{kind} depth"
        ref = model_reference(path or DEPTH_MODEL_IDS[kind], what, FLAG, MODEL_TYPES[kind])
        tf = transformers_module()
        if not is_model_id(ref) and not (Path(ref) / "preprocessor_config.json").is_file():
            raise OmppInputError(f"{kind} depth: expected preprocessor_config.json in {ref} "
                                 "(save the image processor beside the model)")
        self.model = from_pretrained(getattr(tf, DEPTH_MODELS[kind]), ref, what, FLAG,
                                     "--depth motion", MODEL_TYPES[kind]).eval().to(device)
        self.processor = from_pretrained(tf.AutoImageProcessor, ref, what, FLAG,
                                         "--depth motion")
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
