"""Build a corpus of procedural buildings with JuPedSim crowds for training and testing priors.

python -m experiments.make_corpus [--n 40] [--seed 0] [--out runs/corpus] [--people-scale 1.0]

Building i is drawn from (seed, i), so the same arguments give the same
corpus, and a stopped run resumes: buildings already written with the same
draw are kept. Writes, per building, the ROS map (PNG), the 1 m floor-field
counts, metadata and (test buildings) the 1 Hz tracks, then corpus.json,
corpus.md and corpus.png. Needs the scenes extra: `make scenes-deps`.
The work is done by `bff_jax.app.make_corpus.run`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bff_jax.app import make_corpus


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=40, help="number of buildings (at least 3)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=make_corpus.DEFAULT_OUT)
    parser.add_argument(
        "--people-scale", type=float, default=1.0, help="fraction of each building's demand (small test corpora)"
    )
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    try:
        index = make_corpus.run(args.out, args.n, args.seed, args.people_scale, progress=not args.no_progress)
    except ImportError as err:
        parser.exit(2, f"make_corpus needs JuPedSim and shapely ({err}); run `make scenes-deps` first\n")
    except ValueError as err:
        parser.exit(2, f"make_corpus: {err}\n")
    print(make_corpus.summary(index))
    print(f"wrote {args.out}/ ({len(index['buildings'])} buildings), corpus.md and corpus.png")


if __name__ == "__main__":
    main()
