from experiments.common.cli import as_program
from experiments.ship_priors.main import main

as_program(main)
