from experiments.common.cli import as_program
from experiments.transfer_thor.main import main

as_program(main)
