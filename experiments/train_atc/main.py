"""`python -m experiments.train_atc`, run by `experiments.common.cli`."""

from experiments.common import cli


def main(argv=None):
    return cli.main("train_atc", argv)
