"""Table I over runs that differ only in their seed: mean ± standard deviation (and range) of each row.

python -m experiments.seed_table runs/real_atc_s0 runs/real_atc_s1 runs/real_atc_s2
       [--out docs/results/real_atc/table1_seeds]

The work is done by `bff_jax.app.seed_table.run`.
"""

from __future__ import annotations

import argparse

from bff_jax.app import seed_table


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="run folders with a table1.json each")
    parser.add_argument("--out", help="write OUT.md and OUT.json too")
    args = parser.parse_args(argv)
    try:
        print(seed_table.run(args.runs, args.out), end="")
    except ValueError as err:
        parser.exit(2, f"seed_table: {err}\n")


if __name__ == "__main__":
    main()
