"""Fixed alpha = 5 against alpha fitted by empirical Bayes, on the simulated scenes and the ETH scenes.

python -m experiments.alpha_study [--priors RUN] [--ewap-dir ../shared/data/ewap] [--out runs/alpha_study] [...]

Every evaluation setting has an option (--help lists them); the work is
done by `bff_jax.app.alpha_study.run`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bff_jax.app import alpha_study
from bff_jax.app import settings as app_settings


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    app_settings.add_arguments(parser, training=False, skip=("alpha",))
    parser.add_argument("--priors", help="a train_atc results folder (default runs/train_atc, else the shipped priors)")
    default_ewap = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ewap"
    parser.add_argument(
        "--ewap-dir",
        default=str(default_ewap) if default_ewap.is_dir() else None,
        help="the ETH scenes (default ../shared/data/ewap when there); '' to leave them out",
    )
    args, settings, _ = app_settings.parse(parser, argv)
    try:
        return alpha_study.run(
            settings,
            args.out or alpha_study.DEFAULT_OUT,
            args.priors,
            args.data_dir,
            args.ewap_dir,
            preset_given=bool(args.preset),
        )
    except ValueError as err:
        parser.exit(2, f"alpha_study: {err}\n")


if __name__ == "__main__":
    main()
