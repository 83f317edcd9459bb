"""Real pedestrians: train a prior on one ETH scene, evaluate on the other, and the mall priors on both.

python -m experiments.transfer_eth --data-dir ../shared/data/ewap [--train-scene hotel] [--test-scene eth]
       [--chunk 200] [--priors RUN] [--preset ...] [--out runs/transfer_eth]

--data-dir is the EWAP folder (seq_eth/, seq_hotel/); --chunk defaults to
200 here. The work is done by `bff_jax.app.transfer_eth.run`.
"""

from __future__ import annotations

import argparse

from bff_jax.app import settings as app_settings
from bff_jax.app import transfer_eth
from bff_jax.io import ewap


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    app_settings.add_arguments(
        parser,
        defaults={"chunk": transfer_eth.DEFAULT_CHUNK},
        training=True,
        skip=("fit_on",),
        data_dir_help="the EWAP folder (seq_eth/, seq_hotel/)",
    )
    parser.add_argument("--train-scene", default="hotel", choices=ewap.SCENE_NAMES)
    parser.add_argument("--test-scene", default="eth", choices=ewap.SCENE_NAMES)
    parser.add_argument(
        "--priors", help="a run folder or pretrained:NAME with mall priors (default: the best shipped set)"
    )
    args, settings, why = app_settings.parse(parser, argv)
    if args.data_dir is None:
        parser.error("--data-dir is required: the folder holding seq_eth/ and seq_hotel/")
    print(why)
    try:
        return transfer_eth.run(
            settings,
            args.out or transfer_eth.DEFAULT_OUT,
            args.data_dir,
            args.train_scene,
            args.test_scene,
            args.priors,
            progress=not args.no_progress,
        )
    except ValueError as err:
        parser.exit(2, f"transfer_eth: {err}\n")


if __name__ == "__main__":
    main()
