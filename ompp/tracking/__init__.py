"""Tracking with a fitted model: queries (grids, dense pixels, files), inference (every
query through every frame, with occlusion), and ``Tracks``, the result."""
