"""Configuration: frozen, documented dataclasses and the named presets.

Every constant of the paper or the authors' release lives here, or for the preparation in
``data_prep/config.py``, as a named field; the code reads fields, never literals. The CLI
and the notebooks build the same objects, usually via ``preset(name)`` followed by
``with_fields`` (dotted names such as ``prep.flow.max_gap``) or ``with_ablation``.

One module per section, each dataclass with its checks beside it: ``model`` (grids and
coupling blocks), ``camera`` (camera and depth maps), ``loss``, ``train``, ``inference``,
``log``; ``tracker`` (``TrackerConfig``, all of them), ``presets`` and ``fields``
(changing a config by name). Everything is imported from here: ``from ompp.config import
preset, with_fields``.
"""

# the preparation's configs live beside the code that reads them; re-exported so that a
# whole TrackerConfig is built from one module
from data_prep.config import (ChainConfig, DepthPriorConfig, FeatureConfig, FlowConfig,
                              MatchConfig, MatchFilterConfig, PrepConfig, VideoConfig)
from ompp.config.camera import CameraConfig, DepthConfig
from ompp.config.fields import (BOOL_WORDS, budget_line, budget_steps, field_value, for_frames,
                                with_fields, with_iterations)
from ompp.config.inference import InferenceConfig
from ompp.config.log import LogConfig
from ompp.config.loss import LossConfig
from ompp.config.model import BACKEND_FIELDS, DeformConfig, GridConfig
from ompp.config.presets import (ABLATIONS, EXPLORE_POINTS_PER_PAIR, EXPLORE_STEPS, PRESETS,
                                 Priors, choices, cpu, demo, explore, occlusion_fallback,
                                 occlusion_warning, paper, preset, tiny, with_ablation,
                                 with_priors, with_seed)
from ompp.config.tracker import TrackerConfig
from ompp.config.train import RUN_CONTROL_FIELDS, TrainConfig

__all__ = [
    "ChainConfig", "DepthPriorConfig", "FeatureConfig", "FlowConfig", "MatchConfig",
    "MatchFilterConfig", "PrepConfig", "VideoConfig",
    "GridConfig", "DeformConfig", "CameraConfig", "DepthConfig", "LossConfig", "TrainConfig",
    "RUN_CONTROL_FIELDS", "BACKEND_FIELDS", "InferenceConfig", "LogConfig", "TrackerConfig",
    "paper", "cpu", "demo", "explore", "tiny", "EXPLORE_STEPS", "EXPLORE_POINTS_PER_PAIR",
    "PRESETS", "ABLATIONS", "preset", "choices", "with_ablation", "Priors", "with_priors",
    "with_seed",
    "occlusion_fallback", "occlusion_warning", "with_iterations", "for_frames", "budget_steps",
    "budget_line",
    "field_value",
    "with_fields", "BOOL_WORDS"]
