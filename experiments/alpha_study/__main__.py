from experiments.alpha_study.main import main
from experiments.common.cli import as_program

as_program(main)
