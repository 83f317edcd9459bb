"""The application layer: experiment settings, run folders, the experiments themselves, figures and the `bff` command.

It imports the library (the core, `bff_jax.io`, `bff_jax.prior`); the library never imports it.
"""
