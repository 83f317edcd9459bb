"""`python -m experiments.cliff_checks`, run by `experiments.common.cli`."""

from experiments.common import cli


def main(argv=None):
    return cli.main("cliff_checks", argv)
