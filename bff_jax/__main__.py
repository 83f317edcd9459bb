from bff_jax.app.cli import run

run()
