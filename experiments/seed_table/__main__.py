from experiments.common.cli import as_program
from experiments.seed_table.main import main

as_program(main)
