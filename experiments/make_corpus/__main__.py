from experiments.common.cli import as_program
from experiments.make_corpus.main import main

as_program(main)
