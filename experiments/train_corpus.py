"""Train the BFF priors on many buildings: a corpus of procedural buildings, plus the real ATC training hours.

python -m experiments.train_corpus [--corpus bff_jax/data/corpus] [--atc ../shared/data/atc-20121024]
       [--balance 0.5] [--cell-weight none|sqrt|log] [--preset paper|cpu|quick] [--out runs/train_corpus] [...]

--corpus is a folder made by `python -m experiments.make_corpus` (default:
the 40 buildings shipped in the package); --atc
adds the real ATC hours 9-14 (their _train files) as one more building.
--balance is the sampler's power: 0 samples cells uniformly, 1 gives every
building the same share. A stopped run resumes from its checkpoints. The
work is done by `bff_jax.app.train_corpus.run`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bff_jax.app import settings as app_settings
from bff_jax.app import train_corpus
from bff_jax.io import corpus
from bff_jax.prior.environments import CELL_WEIGHTS


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    app_settings.add_arguments(parser, training=True, skip=("fit_on",), data_dir_help="unused here: see --corpus")
    parser.add_argument(
        "--corpus", type=Path, default=corpus.default_corpus_dir(), help="a corpus folder (default: the shipped one)"
    )
    parser.add_argument("--atc", type=Path, help="the real ATC folder (hourly layout) to add its hours 9-14")
    parser.add_argument("--balance", type=float, default=train_corpus.DEFAULT_BALANCE, help="sampler power, 0..1")
    parser.add_argument(
        "--cell-weight", choices=CELL_WEIGHTS, default="none", help="weigh cells by their observations too"
    )
    args, settings, why = app_settings.parse(parser, argv)
    if args.data_dir is not None:
        parser.error("--data-dir is not used by train_corpus: give the corpus with --corpus")
    print(why)
    try:
        return train_corpus.run(
            settings,
            args.out or train_corpus.DEFAULT_OUT,
            args.corpus,
            args.atc,
            args.balance,
            args.cell_weight,
            progress=not args.no_progress,
        )
    except ValueError as err:
        parser.exit(2, f"train_corpus: {err}\n")


if __name__ == "__main__":
    main()
