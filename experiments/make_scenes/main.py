"""`python -m experiments.make_scenes`, run by `experiments.common.cli`."""

from experiments.common import cli


def main(argv=None):
    return cli.main("make_scenes", argv)
