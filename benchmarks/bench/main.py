"""`python -m benchmarks.bench`, run by `experiments.common.cli` like every experiment."""

from experiments.common import cli


def main(argv=None):
    return cli.main("benchmarks.bench", argv)
