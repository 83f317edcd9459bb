"""`python -m experiments.effective_alpha`, run by `experiments.common.cli`."""

from experiments.common import cli


def main(argv=None):
    return cli.main("effective_alpha", argv)
