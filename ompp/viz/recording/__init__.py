"""Rerun recordings of a run: what a run logs and how it is read back.

Entity paths are the constants below; timelines are ``iteration`` (fitting), ``frame``
(video time) and ``clip`` (an evaluation's scores). Images are JPEG, depth is 16-bit
millimetres of the depth maps' own units, and everything is logged at the working
resolution scaled to ``LogConfig.max_side`` (depth to ``LogConfig.depth_max_side``, as
Rerun stores depth uncompressed), so a recording stays small. ``NullRecorder`` has the
same methods and does nothing: code that logs never checks whether logging is on.
"""

from ompp.fit.recorder import NullRecorder
from ompp.viz.recording.blueprint import default_blueprint, inputs_blueprint, lifted_blueprint
from ompp.viz.recording.entities import (
    APP_ID, ITERATION, FRAME, CLIP, SCORES, LOSS, LOG_LOSS, LR, GRAD_NORM, CORRESPONDENCES,
    VIDEO, RGB, TRACKS, TRAILS, FINAL_TRACKS, FINAL_TRAILS, FINAL_CONFIDENCE, DEPTH, DEPTH_PRIOR,
    OCCLUSION, MATCHES, FLOW,
    QUERIES, TRUTH, RESIDUALS, RESIDUAL_BY_FRAME, CONFIG, COMMAND, BACKEND, METRICS, NOTEBOOK,
    VISIBLE_RGB, OCCLUDED_RGB, TRUTH_RGB, QUERY_RGB)
from ompp.viz.recording.log_scores import scores_blueprint
from ompp.viz.recording.read import recording_summary
from ompp.viz.recording.recorder import Recorder, Tee, partial_path, recording_name

__all__ = ["NullRecorder", "Recorder", "Tee", "default_blueprint", "inputs_blueprint",
           "lifted_blueprint",
           "partial_path", "recording_name", "recording_summary", "scores_blueprint",
           "APP_ID", "ITERATION", "FRAME", "CLIP", "SCORES", "LOSS", "LOG_LOSS", "LR",
           "GRAD_NORM",
           "CORRESPONDENCES", "VIDEO", "RGB", "TRACKS", "TRAILS", "FINAL_TRACKS",
           "FINAL_TRAILS", "FINAL_CONFIDENCE", "DEPTH", "DEPTH_PRIOR", "OCCLUSION", "MATCHES",
           "FLOW", "QUERIES",
           "TRUTH", "RESIDUALS", "RESIDUAL_BY_FRAME", "CONFIG", "COMMAND", "BACKEND",
           "METRICS", "NOTEBOOK", "VISIBLE_RGB", "OCCLUDED_RGB", "TRUTH_RGB", "QUERY_RGB"]
