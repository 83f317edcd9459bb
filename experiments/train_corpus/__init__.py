"""Train the BFF priors on many buildings: a corpus of procedural buildings, plus the real ATC training hours."""
