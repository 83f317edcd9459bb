"""`python -m experiments.seed_table`, run by `experiments.common.cli`."""

from experiments.common import cli


def main(argv=None):
    return cli.main("seed_table", argv)
