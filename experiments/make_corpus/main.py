"""`python -m experiments.make_corpus`, run by `experiments.common.cli`."""

from experiments.common import cli


def main(argv=None):
    return cli.main("make_corpus", argv)
