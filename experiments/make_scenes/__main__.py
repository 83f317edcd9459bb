from experiments.common.cli import as_program
from experiments.make_scenes.main import main

as_program(main)
