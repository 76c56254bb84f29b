"""Tiny randomly initialised learned models, saved the way users save real ones, so that the
tests load them through the very code users call (no weights are downloaded anywhere)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch


def needs(module: str):
    """Skip unless ``module`` imports (the learned extra: pip install -e '.[learned]')."""
    try:
        __import__(module)
    except Exception as e:  # torchvision beside a mismatched torch raises RuntimeError
        pytest.skip(f"{module} does not import here ({type(e).__name__}); install the "
                    "learned extra (environment.md)")


def save_raft_small(path: Path, zero_flow: bool = False) -> Path:
    """A random raft_small state dict; with ``zero_flow`` its flow head outputs zeros, so the
    model predicts zero flow at any size (an oracle for the padding and rescaling)."""
    needs("torchvision")
    from torchvision.models.optical_flow import raft_small
    torch.manual_seed(0)
    state = raft_small(weights=None, progress=False).state_dict()
    if zero_flow:
        for k in ("update_block.flow_head.conv2.weight", "update_block.flow_head.conv2.bias"):
            state[k] = torch.zeros_like(state[k])
    torch.save(state, path)
    return path


def _backbone(tf, layers: int, out_features: bool):
    kw = dict(hidden_size=32, num_hidden_layers=layers, num_attention_heads=2,
              intermediate_size=64, patch_size=14, image_size=56)
    if out_features:
        kw.update(out_features=[f"stage{k}" for k in range(1, layers + 1)],
                  reshape_hidden_states=False)
    return tf.Dinov2Config(**kw)


def save_depth_model(kind: str, folder: Path) -> Path:
    """A tiny ZoeDepth or Depth Anything (metric) model with its image processor."""
    needs("transformers")
    import transformers as tf
    torch.manual_seed(0)
    bb = _backbone(tf, 4, True)
    if kind == "zoedepth":
        cfg = tf.ZoeDepthConfig(
            backbone_config=bb, neck_hidden_sizes=[16] * 4, fusion_hidden_size=16,
            bottleneck_features=16, bin_embedding_dim=16, num_attractors=[4, 2, 2, 1],
            num_relative_features=8, patch_transformer_hidden_size=16,
            patch_transformer_intermediate_size=16, patch_transformer_num_attention_heads=2,
            num_patch_transformer_layers=1,
            bin_configurations=[dict(n_bins=16, min_depth=1e-3, max_depth=80.0, name="kitti")])
        model = tf.ZoeDepthForDepthEstimation(cfg)
        proc = tf.ZoeDepthImageProcessor(size={"height": 56, "width": 84})
    else:
        cfg = tf.DepthAnythingConfig(
            backbone_config=bb, reassemble_hidden_size=32, neck_hidden_sizes=[16] * 4,
            fusion_hidden_size=16, head_hidden_size=8, depth_estimation_type="metric",
            max_depth=20)
        model = tf.DepthAnythingForDepthEstimation(cfg)
        proc = tf.DPTImageProcessor(size={"height": 56, "width": 84}, keep_aspect_ratio=True,
                                    ensure_multiple_of=14, do_pad=False)
    model.save_pretrained(folder)
    proc.save_pretrained(folder)
    return folder


def save_dinov2(folder: Path) -> Path:
    needs("transformers")
    import transformers as tf
    torch.manual_seed(0)
    tf.Dinov2Model(_backbone(tf, 2, False)).save_pretrained(folder)
    return folder
