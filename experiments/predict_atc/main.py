"""`python -m experiments.predict_atc`, run by `experiments.common.cli`."""

from experiments.common import cli


def main(argv=None):
    return cli.main("predict_atc", argv)
