"""Running the pipeline on one video in a work folder (prepare, fit, track), with its lock,
and many videos at once in worker processes or on Ray."""
