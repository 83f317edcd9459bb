from experiments.common.cli import as_program
from experiments.transfer_real.main import main

as_program(main)
