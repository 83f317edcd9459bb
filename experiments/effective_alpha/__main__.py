from experiments.common.cli import as_program
from experiments.effective_alpha.main import main

as_program(main)
