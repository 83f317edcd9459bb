from experiments.common.cli import as_program
from experiments.hourly_atc.main import main

as_program(main)
