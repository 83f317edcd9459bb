"""Train the BFF priors on the mall (ATC) and evaluate them on its test day (Fig. 3, Table I, Fig. 4).

python -m experiments.train_atc [--preset paper|cpu|quick] [--data-dir DIR] [--out runs/train_atc] [...]

Floor-field ground truth at 1 m from ATC-W (training day) and ATC-S (test
day, validation); one network per input resolution; then the curves of
BFF(prior, D[n]), BFF(uniform, D[n]) and FF(D[n]) on the whole of ATC-S.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bff_jax import datasets, pipeline, presets


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    presets.add_arguments(parser, training=True)
    args = parser.parse_args(argv)
    try:
        settings, why = presets.settings_from_args(args)
    except ValueError as err:
        parser.error(str(err))
    print(why)
    data_dir = Path(args.data_dir) if args.data_dir else datasets.default_data_dir()
    out = Path(args.out or "runs/train_atc")
    progress = not args.no_progress
    try:
        env, train_day = pipeline.load_atc(data_dir, settings)
    except ValueError as err:
        parser.exit(2, f"train_atc: {err}\n")
    source = pipeline.data_source(data_dir)
    pipeline.write_json(out / "settings.json", settings.to_dict() | {"data_source": source})
    runs = {}
    for resolution in settings.resolutions:
        runs[resolution] = out / "priors" / f"{resolution:g}"
        try:
            pipeline.train_prior(env.occupancy, env.grid, train_day, env.evaluation, resolution, settings,
                                 runs[resolution], progress)
        except ValueError as err:
            parser.exit(2, f"train_atc: {err} (to start afresh, choose another --out or remove {out})\n")
    priors = pipeline.map_priors(runs, env, out, settings, expected_net=settings.net, progress=progress)
    curves = pipeline.evaluate(env, priors, settings)
    record = pipeline.curves_record(env, curves, settings, source, priors)
    pipeline.write_json(out / "curves_atc.json", record)
    pipeline.fig3({env.name: record}, out / "fig3.png")
    table = pipeline.write_table(out, {env.name: record})
    best = pipeline.best_prior(curves)
    pipeline.fig4(env, best, priors[best], settings, out / "fig4_atc.png")
    files = ["curves_atc.json", "fig3.png", "table1.md", "table1.json", "fig4_atc.png", "prior_atcs_*.npz/png", "priors/<res>/"]
    print(pipeline.summary(f"train_atc: {env.label}", settings, source, table, out, files))
    return record


if __name__ == "__main__":
    main()
