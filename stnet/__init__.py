"""stnet: the STNet audio-visual speaker tracker, its data, training, evaluation and command line."""
