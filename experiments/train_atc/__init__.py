"""Train the BFF priors on the mall (ATC) and evaluate them on its test day (Fig. 3, Table I, Fig. 4)."""
