"""`python -m experiments.real_atc`, run by `experiments.common.cli`."""

from experiments.common import cli


def main(argv=None):
    return cli.main("real_atc", argv)
