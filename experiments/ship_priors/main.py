"""`python -m experiments.ship_priors`, run by `experiments.common.cli`."""

from experiments.common import cli


def main(argv=None):
    return cli.main("ship_priors", argv)
