"""Build a corpus of procedural buildings with JuPedSim crowds for training and testing priors."""
