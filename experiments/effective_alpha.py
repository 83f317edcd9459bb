"""Alpha fitted on raw counts against alpha fitted on effective counts (each person once per cell), held out.

python -m experiments.effective_alpha [--shared ../shared/data] [--out runs/effective_alpha]

Scores both fits (and alpha = 5) by held-out log likelihood and average
likelihood on the embedded simulated scenes and, from --shared, on the real
ATC hours 15-20, THÖR3 and the ETH scenes, with the shipped priors. The work
is done by `bff_jax.app.effective_alpha.run`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bff_jax.app import effective_alpha
from bff_jax.app import settings as app_settings


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, help="folder with atc-20121024/, thor/, ewap/ (each optional)")
    parser.add_argument("--out", type=Path, default=effective_alpha.DEFAULT_OUT)
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    if args.shared is not None and not args.shared.is_dir():
        parser.error(f"--shared {args.shared}: no such folder")
    try:
        effective_alpha.run(app_settings.preset("cpu"), args.out, args.shared, progress=not args.no_progress)
    except ValueError as err:
        parser.exit(2, f"effective_alpha: {err}\n")


if __name__ == "__main__":
    main()
