"""The paper's experiment on the real ATC mall: priors from the morning hours, curves on the afternoon."""
