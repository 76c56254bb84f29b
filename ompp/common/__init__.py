"""Helpers every stage shares, data preparation included: errors, pixel units, progress,
the compute device, safe output files, the pinhole camera and evenly spread indices."""
