"""Apply the trained priors to the unseen environment (KTH): prior maps, curves, Table I, Fig. 3 and 4."""
