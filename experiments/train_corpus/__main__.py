from experiments.common.cli import as_program
from experiments.train_corpus.main import main

as_program(main)
