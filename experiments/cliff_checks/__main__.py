from experiments.cliff_checks.main import main
from experiments.common.cli import as_program

as_program(main)
