"""`python -m experiments.predict_thor3`, run by `experiments.common.cli`."""

from experiments.common import cli


def main(argv=None):
    return cli.main("predict_thor3", argv)
