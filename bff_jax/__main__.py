from bff_jax.cli.main import run

run()
