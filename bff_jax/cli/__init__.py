"""The `bff` command line: prior maps, Bayesian updates, evaluation, plots and exports on your own map and tracks.

One module per command (`prior`, `update`, `evaluate`, `plot`, `pretrained`,
`export`), each with `add_parser(subparsers)` and `run(args)`; `main` builds
the parser and maps errors to exit codes. A command module imports only the
standard library and JAX-free parts of bff_jax (`defaults`, `errors`,
`pretrained`) at its top; what a command computes with it imports in the
functions that run it, so `bff --help` and `bff <command> --help` answer
without loading JAX.
"""
