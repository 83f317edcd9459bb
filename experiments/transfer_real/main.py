"""`python -m experiments.transfer_real`, run by `experiments.common.cli`."""

from experiments.common import cli


def main(argv=None):
    return cli.main("transfer_real", argv)
