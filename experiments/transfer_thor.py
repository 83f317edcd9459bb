"""Priors on a real lab room no network saw (THÖR3): prior maps over the room, Table I, curves, Fig. 4.

python -m experiments.transfer_thor --data-dir ../shared/data/thor [--priors RUN_OR_PRETRAINED]
       [--chunk 100] [--cliff FILE ...] [--out runs/transfer_thor] [...]

--data-dir holds one ROS map YAML and headerless CSV runs; --priors is a run
folder or pretrained:NAME (default: the shipped set with the highest mean %
at n = 0 on the unseen real scenes, `bff pretrained` lists them). The work
is done by `bff_jax.app.transfer_thor.run`.
"""

from __future__ import annotations

import argparse

from bff_jax.app import settings as app_settings
from bff_jax.app import transfer_thor


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    app_settings.add_arguments(
        parser,
        defaults={"chunk": transfer_thor.DEFAULT_CHUNK},
        training=False,
        data_dir_help="the THÖR folder (one map YAML + headerless CSV runs)",
    )
    parser.add_argument("--priors", help="a run folder or pretrained:NAME (default: the best shipped set)")
    parser.add_argument(
        "--cliff",
        nargs="+",
        default=[],
        metavar="FILE",
        help="CLiFF-maps of the room (XML or CSV), each a Table I row, e.g. ../shared/data/cliff/thor3_cliff.csv",
    )
    args, settings, why = app_settings.parse(parser, argv)
    if args.data_dir is None:
        parser.error("--data-dir is required: the THÖR folder, e.g. ../shared/data/thor")
    print(f"evaluation settings: {why}")
    try:
        return transfer_thor.run(
            settings,
            args.out or transfer_thor.DEFAULT_OUT,
            args.data_dir,
            args.priors,
            preset_given=bool(args.preset),
            progress=not args.no_progress,
            cliffs=args.cliff,
        )
    except ValueError as err:
        parser.exit(2, f"transfer_thor: {err}\n")


if __name__ == "__main__":
    main()
