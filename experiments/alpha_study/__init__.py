"""Fixed alpha = 5 against alpha fitted by empirical Bayes, on the simulated scenes and the ETH scenes."""
