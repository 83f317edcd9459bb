"""Apply the trained priors to the unseen environment (KTH): prior maps, curves, Table I, Fig. 3 and 4.

python -m experiments.transfer_kth [--priors RUN] [--data-dir DIR] [--out runs/transfer_kth] [...]

--priors is a run folder or pretrained:NAME; the default is runs/train_atc when
it holds trained priors (the demo's first step), else the best shipped set
(`bff pretrained` says which).
The work is done by `bff_jax.app.transfer_kth.run`.
"""

from __future__ import annotations

import argparse

from bff_jax.app import settings as app_settings
from bff_jax.app import transfer_kth


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    app_settings.add_arguments(parser, training=False)
    parser.add_argument(
        "--priors", help="a run folder or pretrained:NAME (default: runs/train_atc, else the best shipped set)"
    )
    args, settings, why = app_settings.parse(parser, argv)
    print(f"evaluation settings: {why}")
    try:
        return transfer_kth.run(
            settings,
            args.out or transfer_kth.DEFAULT_OUT,
            args.priors,
            args.data_dir,
            preset_given=bool(args.preset),
            progress=not args.no_progress,
        )
    except ValueError as err:
        parser.exit(2, f"transfer_kth: {err}\n")


if __name__ == "__main__":
    main()
