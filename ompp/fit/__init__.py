"""Fitting the model to a prepared scene: the losses, the correspondence sampler,
supervision from other tracks, the training loop and its pieces (resume, step,
checkpoint, stop), and what each step reports."""
