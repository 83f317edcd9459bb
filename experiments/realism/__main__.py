from experiments.common.cli import as_program
from experiments.realism.main import main

as_program(main)
