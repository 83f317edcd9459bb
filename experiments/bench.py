"""Benchmarks at the paper's scale, written to bench.json and bench.md.

python -m experiments.bench [--sections limits,core,ingest,stream,network,profile,peer] [--out runs/bench] [...]

Every option is a field of `bff_jax.app.bench.BenchOptions` (--help lists
them); the work is done by `bff_jax.app.bench.run`.
"""

from __future__ import annotations

import argparse
import sys

from bff_jax.app import bench, config


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    config.add_arguments(parser, bench.BenchOptions, "benchmark options")
    parser.add_argument("--out", default="runs/bench")
    args = parser.parse_args(argv)
    try:
        options = bench.BenchOptions(**config.overrides(args, bench.BenchOptions))
    except ValueError as err:
        parser.error(str(err))
    command = " ".join(["python", "-m", "experiments.bench", *(sys.argv[1:] if argv is None else argv)])
    return bench.run(options, args.out, command)


if __name__ == "__main__":
    main()
