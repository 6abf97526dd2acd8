"""Files a run leaves behind: the run directory, checkpoints and the MJCF of a hand."""
