"""data_prep: turning a video into the inputs of the optimisation (frames, flows, depth,
long-term matches), cached in a scene folder (see data_prep/README.md)."""
