"""One transfer table on buildings no network saw: the simulated library, THÖR3, eth, hotel, ATC, corpus tests.

python -m experiments.transfer_table [--shared ../shared/data] [--corpus bff_jax/data/corpus]
       [--row NAME=RUN[,RUN...]]... [--out runs/transfer_table]

Rows: uniform, the shipped sim-mall and atc-real sets, and each --row (a
name and one or more run folders or pretrained:NAME, e.g. one per seed).
Writes table_transfer.md and table_transfer.json. The work is done by
`bff_jax.app.transfer_table.run`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bff_jax.app import transfer_table
from bff_jax.io import corpus


def parse_row(text: str) -> tuple[str, list[str]]:
    name, sep, runs = text.partition("=")
    if not sep or not name or not runs:
        raise argparse.ArgumentTypeError(f"expected NAME=RUN[,RUN...], got {text!r}")
    return name, [r for r in runs.split(",") if r]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, help="folder with thor/, ewap/, atc-20121024/ (each optional)")
    parser.add_argument(
        "--corpus",
        type=Path,
        default=corpus.default_corpus_dir(),
        help="a corpus folder whose test buildings become scenes (default: the shipped corpus)",
    )
    parser.add_argument("--row", type=parse_row, action="append", default=[], help="NAME=RUN[,RUN...]")
    parser.add_argument("--out", type=Path, default=transfer_table.DEFAULT_OUT)
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    rows = dict(transfer_table.DEFAULT_ROWS) | dict(args.row)
    try:
        record = transfer_table.run(args.out, rows, args.shared, args.corpus, progress=not args.no_progress)
    except ValueError as err:
        parser.exit(2, f"transfer_table: {err}\n")
    print(transfer_table.table(record))
    print(f"wrote {args.out}/table_transfer.md and table_transfer.json")


if __name__ == "__main__":
    main()
