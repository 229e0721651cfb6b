"""Training: the curriculum trainer, its callbacks, checkpoints and run folders."""
