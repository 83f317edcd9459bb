"""The paper's experiment on the real ATC mall: priors from the morning hours, curves on the afternoon.

python -m experiments.real_atc --data-dir ../shared/data/atc-20121024 [--train-hours 9-14] [--test-hours 15-20]
       [--sim-priors pretrained:sim-mall | none] [--cliff FILE ...] [--preset paper|cpu|quick]
       [--out runs/real_atc] [...]

--data-dir is a folder in the hourly layout of the public map-of-dynamics
code (localization_grid.yaml, hourly/atc-<mmdd>-<h>_<train|test>.csv). The
work is done by `bff_jax.app.real_atc.run`.
"""

from __future__ import annotations

import argparse

from bff_jax.app import real_atc
from bff_jax.app import settings as app_settings


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    app_settings.add_arguments(
        parser,
        training=True,
        skip=("fit_on",),
        defaults={"min_cell_count": real_atc.DEFAULT_MIN_CELL_COUNT},
        data_dir_help="the hourly ATC folder (localization_grid.yaml, hourly/atc-<mmdd>-<h>_<train|test>.csv)",
    )
    hours = parser.add_argument_group("the hour split")
    hours.add_argument(
        "--train-hours",
        type=real_atc.hours_argument,
        default=real_atc.DEFAULT_TRAIN_HOURS,
        help=f"hours whose _train files train the priors and _test files validate them "
        f"(default {real_atc.DEFAULT_TRAIN_HOURS})",
    )
    hours.add_argument(
        "--test-hours",
        type=real_atc.hours_argument,
        default=real_atc.DEFAULT_TEST_HOURS,
        help=f"hours whose files (train and test) build and score the curves (default {real_atc.DEFAULT_TEST_HOURS})",
    )
    parser.add_argument(
        "--sim-priors",
        default=real_atc.DEFAULT_SIM_PRIORS,
        help=f"priors trained elsewhere for extra Table I rows: a run folder, pretrained:NAME, or none "
        f"(default {real_atc.DEFAULT_SIM_PRIORS})",
    )
    parser.add_argument(
        "--cliff",
        nargs="+",
        default=[],
        metavar="FILE",
        help="CLiFF-maps of the mall (mod_ros XML or CLiFF-LHMP CSV), each a Table I row beside FF and BFF, "
        "e.g. ../shared/data/cliff/atc-20121024-cliff.csv (default: none)",
    )
    args, settings, why = app_settings.parse(parser, argv)
    if args.data_dir is None:
        parser.error("--data-dir is required: the hourly ATC folder, e.g. ../shared/data/atc-20121024")
    print(why)
    try:
        return real_atc.run(
            settings,
            args.out or real_atc.DEFAULT_OUT,
            args.data_dir,
            args.train_hours,
            args.test_hours,
            None if args.sim_priors.lower() == "none" else args.sim_priors,
            progress=not args.no_progress,
            cliffs=args.cliff,
        )
    except ValueError as err:
        parser.exit(2, f"real_atc: {err}\n")


if __name__ == "__main__":
    main()
