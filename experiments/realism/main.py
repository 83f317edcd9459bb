"""`python -m experiments.realism`, run by `experiments.common.cli`."""

from experiments.common import cli


def main(argv=None):
    return cli.main("realism", argv)
