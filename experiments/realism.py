"""How real is the corpus? Upper bound and people the floor field needs, for corpus buildings and real scenes.

python -m experiments.realism [--corpus bff_jax/data/corpus] [--data-dir ../shared/data] [--out runs/realism]

--data-dir is a folder holding any of atc-20121024/, thor/, ewap/ (real
scenes, each optional); without it only the corpus is tabulated. Writes
realism.json, realism.md and realism.png. The work is done by
`bff_jax.app.realism_report.run`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bff_jax.app import realism_report
from bff_jax.io import corpus


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--corpus", type=Path, default=corpus.default_corpus_dir(), help="default: the shipped one")
    parser.add_argument("--data-dir", type=Path, help="folder with atc-20121024/, thor/, ewap/ (any of them)")
    parser.add_argument("--out", type=Path, default=realism_report.DEFAULT_OUT)
    args = parser.parse_args(argv)
    if args.data_dir is not None and not args.data_dir.is_dir():
        parser.error(f"--data-dir {args.data_dir}: no such folder")
    try:
        record = realism_report.run(args.corpus, args.data_dir, args.out)
    except ValueError as err:
        parser.exit(2, f"realism: {err}\n")
    print(realism_report.table(record))
    print(f"wrote {args.out}/realism.json, realism.md, realism.png")


if __name__ == "__main__":
    main()
