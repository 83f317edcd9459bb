"""`python -m experiments.score_priors`, run by `experiments.common.cli`."""

from experiments.common import cli


def main(argv=None):
    return cli.main("score_priors", argv)
