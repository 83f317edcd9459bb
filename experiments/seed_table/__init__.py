"""Table I over runs that differ only in their seed: mean ± standard deviation (and range) of each row."""
