"""Real pedestrians: train a prior on one ETH scene, evaluate on the other, and the mall priors on both."""
