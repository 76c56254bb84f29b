"""Where a recording puts things: the application id, the two timelines (``iteration`` for
fitting, ``frame`` for video time), every entity path, and the colours of visible,
occluded, ground-truth and query points. The recorder writes these paths, the blueprint
lays them out, and the tests read them back."""

APP_ID = "ompp"
ITERATION = "iteration"
FRAME = "frame"
CLIP = "clip"                     # an evaluation's clips, in order (its scores' timeline)

LOSS = "fit/loss"                 # fit/loss/<term>: every loss term and the total
LOG_LOSS = "fit/log10_loss"       # fit/log10_loss/<term>: the same, log10 (the default view)
LR = "fit/lr"                     # fit/lr/<group>
GRAD_NORM = "fit/grad_norm"       # fit/grad_norm/<group>
CORRESPONDENCES = "fit/correspondences"  # .../flow and .../longterm per step
VIDEO = "video"
RGB = "video/rgb"                 # the frames (JPEG), on the frame timeline
TRACKS = "video/rgb/tracks"       # current (or final) track points over the frames
TRAILS = "video/rgb/trails"       # their recent path
FINAL_TRACKS = "video/rgb/final_tracks"  # tracks of the finished fit (frame timeline only)
FINAL_TRAILS = "video/rgb/final_trails"
FINAL_CONFIDENCE = "video/rgb/final_confidence"  # the final tracks coloured by confidence
DEPTH = "depth/optimised"         # current depth maps (mm)
DEPTH_PRIOR = "depth/prior"       # the prior they started from (mm)
OCCLUSION = "occlusion/predicted"  # predicted occlusion of a grid of points, per frame
MATCHES = "prep/matches"          # long-term matches of sample pairs
FLOW = "prep/flow"                # flow of consecutive frames and its cycle mask
QUERIES = "video/rgb/queries"     # query points, each on its own frame
TRUTH = "video/rgb/truth"         # ground-truth tracks where known (frame timeline only)
PICKED = "video/rgb/picked"       # one picked pixel's path (frame timeline only)
PICKED_DEPTH = "picked/depth"     # its depth and the surface in front of it, per frame
RESIDUALS = "video/rgb/residuals"  # flow probe points coloured by the fit's miss, per frame
RESIDUAL_BY_FRAME = "fit/residual_by_frame"  # bar chart: each frame's mean flow miss (px)
CONFIG = "run/config"             # the full configuration (text, static)
COMMAND = "run/command"           # the command line (text, static)
BACKEND = "run/backend"           # the code that computed the fit (text, static)
METRICS = "run/metrics"           # final scores where the truth is known (text, static)
NOTEBOOK = "notebook"             # notebook/<name>/...: what a step-by-step notebook shows
SCORES = "evaluation"             # evaluation/<metric>/<method> over clips; .../seeds/<run>

VISIBLE_RGB = (40, 220, 90)
OCCLUDED_RGB = (230, 40, 40)
TRUTH_RGB = (60, 200, 255)
QUERY_RGB = (255, 220, 0)
