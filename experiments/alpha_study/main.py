"""`python -m experiments.alpha_study`, run by `experiments.common.cli`."""

from experiments.common import cli


def main(argv=None):
    return cli.main("alpha_study", argv)
