"""Copy a run's best networks into the package as one of its shipped prior sets.

python -m experiments.ship_priors [--run runs/train_atc] [--name sim-mall | atc-real | general]

Then score it on the unseen real scenes: python -m experiments.score_priors --priors pretrained:NAME ...

The work is done by `bff_jax.app.ship_priors.run`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bff_jax.app import ship_priors
from bff_jax.app.rundir import PRETRAINED_SETS, RunDir, pretrained_folder


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, default=Path("runs/train_atc"))
    parser.add_argument("--name", choices=PRETRAINED_SETS, default="sim-mall", help="the shipped set to replace")
    args = parser.parse_args(argv)
    try:
        target = ship_priors.run(RunDir(args.run), pretrained_folder(args.name))
    except ValueError as err:
        parser.exit(2, f"ship_priors: {err}\n")
    size = sum(p.stat().st_size for p in target.rglob("*") if p.is_file())
    print(f"shipped {args.run} to {target} ({size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
