"""Running and supervising: the serial trainer, the local cluster and its supervisor, the role processes, the run
directory, checkpoints, and provenance records."""
