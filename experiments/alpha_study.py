"""Fixed alpha = 5 against alpha fitted by empirical Bayes, on the simulated scenes and the ETH scenes.

python -m experiments.alpha_study [--priors RUN] [--ewap-dir ../shared/data/ewap] [--out runs/alpha_study]

The work is done by `bff_jax.app.alpha_study.run`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bff_jax.app import alpha_study, rundir


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--priors", help="a train_atc results folder (default runs/train_atc, else the shipped priors)")
    parser.add_argument("--data-dir", help="the BFF layout (default: the embedded scenes)")
    default_ewap = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ewap"
    parser.add_argument("--ewap-dir", default=str(default_ewap) if default_ewap.is_dir() else None)
    parser.add_argument("--max-n", type=int, default=140_000)
    parser.add_argument("--out", default="runs/alpha_study")
    args = parser.parse_args(argv)
    priors, chosen = rundir.choose_priors(args.priors)
    print(f"priors: {chosen} ({priors.path})")
    try:
        return alpha_study.run(args.out, priors, args.data_dir, args.ewap_dir, args.max_n)
    except ValueError as err:
        parser.exit(2, f"alpha_study: {err}\n")


if __name__ == "__main__":
    main()
