"""Copy a train_atc run's best checkpoints into the package as its pretrained priors.

python -m experiments.ship_priors [--run runs/train_atc]

Copies settings.json, curves_atc.json, table1.md and, per resolution,
history.json, history.csv, loss.png and checkpoints/best/ (not the last few)
to bff_jax/pretrained/, replacing what was there only once the copy is whole.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

from bff_jax import datasets
from experiments.transfer_kth import complete_run

RUN_FILES = ("settings.json", "curves_atc.json", "table1.md", "fig3.png")
PRIOR_FILES = ("history.json", "history.csv", "loss.png")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, default=Path("runs/train_atc"))
    args = parser.parse_args(argv)
    if not complete_run(args.run):
        parser.exit(2, f"ship_priors: {args.run} is not a complete train_atc run\n")
    target = datasets.pretrained_priors_dir()
    staging = Path(tempfile.mkdtemp(prefix=".pretrained-", dir=target.parent))
    for name in RUN_FILES:
        shutil.copy2(args.run / name, staging / name)
    for prior in sorted((args.run / "priors").iterdir()):
        dest = staging / "priors" / prior.name
        dest.mkdir(parents=True)
        for name in PRIOR_FILES:
            shutil.copy2(prior / name, dest / name)
        shutil.copytree(prior / "checkpoints" / "best", dest / "checkpoints" / "best")
    if target.exists():
        shutil.rmtree(target)
    staging.rename(target)
    size = sum(p.stat().st_size for p in target.rglob("*") if p.is_file())
    print(f"shipped {args.run} to {target} ({size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
