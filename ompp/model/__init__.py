"""The tracking function (the paper's section 3): feature grids, monotonic piecewise-linear
maps, the invertible deformation built from them, per-frame depth maps, and
``tracker.TrackerModel`` that lifts, deforms and projects. ``fast/`` holds the compiled
path of the training step, equal to the reference up to float rounding."""
