"""`python -m experiments.hourly_atc`, run by `experiments.common.cli`."""

from experiments.common import cli


def main(argv=None):
    return cli.main("hourly_atc", argv)
