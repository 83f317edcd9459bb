"""Real pedestrians: train a prior on one ETH scene, evaluate on the other, and the mall priors on both.

python -m experiments.transfer_eth --data-dir ../shared/data/ewap [--train-scene hotel] [--test-scene eth]
       [--chunk 200] [--priors RUN] [--preset ...] [--out runs/transfer_eth]

The work is done by `bff_jax.app.transfer_eth.run`.
"""

from __future__ import annotations

import argparse

from bff_jax.app import rundir, transfer_eth
from bff_jax.app import settings as app_settings


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    app_settings.add_arguments(parser, training=True)
    parser.add_argument("--train-scene", default="hotel", choices=transfer_eth.SCENES)
    parser.add_argument("--test-scene", default="eth", choices=transfer_eth.SCENES)
    parser.add_argument(
        "--priors", help="a train_atc results folder with mall priors (default: runs/train_atc, else the shipped ones)"
    )
    parser.set_defaults(chunk=200)
    args = parser.parse_args(argv)
    if args.data_dir is None:
        parser.error("--data-dir is required: the folder holding seq_eth/ and seq_hotel/")
    try:
        settings, why = app_settings.settings_from_args(args)
    except ValueError as err:
        parser.error(str(err))
    print(why)
    found, chosen = rundir.choose_priors(args.priors)
    mall = found if found.has_trained_priors() else None
    if mall is None:
        print(f"no mall priors found ({chosen}: {found.path}); skipping simulation to reality")
    try:
        return transfer_eth.run(
            settings,
            args.out or "runs/transfer_eth",
            args.data_dir,
            args.train_scene,
            args.test_scene,
            mall,
            progress=not args.no_progress,
        )
    except ValueError as err:
        parser.exit(2, f"transfer_eth: {err}\n")


if __name__ == "__main__":
    main()
