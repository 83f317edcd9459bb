"""Leave one real building out: train the prior on the others, score it on the one it never saw."""
