"""`python -m experiments.transfer_kth`, run by `experiments.common.cli`."""

from experiments.common import cli


def main(argv=None):
    return cli.main("transfer_kth", argv)
