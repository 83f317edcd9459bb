from experiments.common.cli import as_program
from experiments.predict_thor3.main import main

as_program(main)
