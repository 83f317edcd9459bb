"""Time-of-day maps on the real ATC mall: all-day BFF, hourly FF and hourly BFF for each afternoon hour.

python -m experiments.hourly_atc --data-dir ../shared/data/atc-20121024 [--all-day-hours 9-14] [--hours 15-20]
       [--priors pretrained:atc-real] [--resolution 1] [--utc-offset 9] [--out runs/hourly_atc]

The work is done by `bff_jax.app.hourly_atc.run`.
"""

from __future__ import annotations

import argparse

from bff_jax.app import hourly_atc
from bff_jax.app import real_atc as real_atc_app


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", required=True, help="the hourly ATC folder, e.g. ../shared/data/atc-20121024")
    parser.add_argument(
        "--all-day-hours",
        type=real_atc_app.hours_argument,
        default=hourly_atc.DEFAULT_ALL_DAY_HOURS,
        help=f"hours whose files (train and test) build the all-day map (default {hourly_atc.DEFAULT_ALL_DAY_HOURS})",
    )
    parser.add_argument(
        "--hours",
        type=real_atc_app.hours_argument,
        default=hourly_atc.DEFAULT_HOURS,
        help=f"hours modelled one by one, from their _train files, scored on their _test files "
        f"(default {hourly_atc.DEFAULT_HOURS})",
    )
    parser.add_argument(
        "--priors",
        default=hourly_atc.DEFAULT_PRIORS,
        help=f"the learned prior's run (default {hourly_atc.DEFAULT_PRIORS})",
    )
    parser.add_argument(
        "--resolution",
        type=float,
        default=hourly_atc.DEFAULT_RESOLUTION,
        help=f"its input resolution in m/px (default {hourly_atc.DEFAULT_RESOLUTION:g}: atc-real's best on ATC)",
    )
    parser.add_argument(
        "--utc-offset",
        type=float,
        default=hourly_atc.ATC_UTC_OFFSET_H,
        help=f"hours from the files' UTC times to local time (default {hourly_atc.ATC_UTC_OFFSET_H})",
    )
    parser.add_argument("--out", default=str(hourly_atc.DEFAULT_OUT), help=f"results folder ({hourly_atc.DEFAULT_OUT})")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    args = parser.parse_args(argv)
    try:
        return hourly_atc.run(
            args.out,
            args.data_dir,
            args.all_day_hours,
            args.hours,
            args.priors,
            args.resolution,
            args.utc_offset,
            progress=not args.no_progress,
        )
    except ValueError as err:
        parser.exit(2, f"hourly_atc: {err}\n")


if __name__ == "__main__":
    main()
