"""`python -m experiments.transfer_eth`, run by `experiments.common.cli`."""

from experiments.common import cli


def main(argv=None):
    return cli.main("transfer_eth", argv)
