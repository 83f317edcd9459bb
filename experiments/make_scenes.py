"""Regenerate the embedded default data: a simulated mall (two days) and library.

python -m experiments.make_scenes [--out bff_jax/data] [--seed 0] [--scale 1.0] [--figures docs]

Needs the scenes extra: `make scenes-deps` (JuPedSim without its viewer).
The same seed gives the same files. The work is done by `bff_jax.app.make_scenes.run`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from bff_jax.app import make_scenes
from bff_jax.io import datasets


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=datasets.default_data_dir())
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scale", type=float, default=1.0, help="fraction of the default simulated durations")
    parser.add_argument("--figures", type=Path, default=Path("docs"))
    args = parser.parse_args(argv)
    try:
        info = make_scenes.run(args.out, args.seed, args.scale, args.figures)
    except ImportError as err:
        parser.exit(2, f"make_scenes needs JuPedSim and shapely ({err}); run `make scenes-deps` first\n")
    print(json.dumps(info["environments"], indent=1))
    print(f"wrote {args.out} and {args.figures}/mall.png, {args.figures}/library.png")


if __name__ == "__main__":
    main()
