"""Train the BFF priors on the mall (ATC) and evaluate them on its test day (Fig. 3, Table I, Fig. 4).

python -m experiments.train_atc [--preset paper|cpu|quick] [--data-dir DIR] [--out runs/train_atc] [...]

Every setting has an option (--help lists them); the work is done by
`bff_jax.app.train_atc.run`.
"""

from __future__ import annotations

import argparse

from bff_jax.app import settings as app_settings
from bff_jax.app import train_atc


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    app_settings.add_arguments(parser, training=True)
    args, settings, why = app_settings.parse(parser, argv)
    print(why)
    try:
        return train_atc.run(settings, args.out or train_atc.DEFAULT_OUT, args.data_dir, progress=not args.no_progress)
    except ValueError as err:
        parser.exit(2, f"train_atc: {err}\n")


if __name__ == "__main__":
    main()
