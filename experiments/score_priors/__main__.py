from experiments.common.cli import as_program
from experiments.score_priors.main import main

as_program(main)
