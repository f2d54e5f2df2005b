"""Learning values: the losses, the trainer, the per-method settings and the five methods."""
