"""Apply the trained priors to the unseen environment (KTH): prior maps, curves, Table I, Fig. 3 and 4.

python -m experiments.transfer_kth [--priors RUN] [--data-dir DIR] [--out runs/transfer_kth] [...]

--priors is a train_atc results folder; the default is runs/train_atc when it
holds trained priors, else the pretrained priors shipped with the package.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from bff_jax import datasets, pipeline, presets
from bff_jax.nets import NetConfig
from bff_jax.train import TrainConfig

DEFAULT_RUN = Path("runs/train_atc")


def complete_run(run: Path) -> bool:
    """A train_atc folder with settings and a best checkpoint for each of its resolutions."""
    try:
        resolutions = json.loads((run / "settings.json").read_text())["resolutions"]
    except (OSError, ValueError, KeyError):
        return False
    return all(any((run / "priors" / f"{r:g}" / "checkpoints" / "best").glob("[0-9]*")) for r in resolutions)


def choose_priors(arg: str | None) -> tuple[Path, str]:
    if arg:
        return Path(arg), "from --priors"
    if complete_run(DEFAULT_RUN):
        return DEFAULT_RUN, "the latest train_atc run"
    return datasets.pretrained_priors_dir(), "the pretrained priors shipped with the package"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    presets.add_arguments(parser, training=False)
    parser.add_argument("--priors", help="a train_atc results folder (default: runs/train_atc, else the shipped priors)")
    args = parser.parse_args(argv)
    try:
        settings, why = presets.settings_from_args(args)
    except ValueError as err:
        parser.error(str(err))
    priors_dir, chosen = choose_priors(args.priors)
    if not complete_run(priors_dir):
        parser.exit(2, f"transfer_kth: {priors_dir} holds no trained priors (settings.json and "
                       "priors/<resolution>/checkpoints/best); run experiments.train_atc first\n")
    trained = json.loads((priors_dir / "settings.json").read_text())
    trained_net = NetConfig.from_dict(trained["net"])
    if args.preset and settings.net != trained_net:
        parser.exit(2, f"transfer_kth: the priors in {priors_dir} were trained with another network configuration "
                       f"({trained['preset']} preset: {trained_net}) than --preset {args.preset} asks for; "
                       "drop --preset to use theirs\n")
    settings = dataclasses.replace(settings, net=trained_net, train=TrainConfig(**trained["train"]),
                                   resolutions=tuple(trained["resolutions"]), preset=trained["preset"])
    print(f"priors: {chosen} ({priors_dir}), trained with the {trained['preset']} preset; "
          f"evaluation settings: {why}")
    data_dir = Path(args.data_dir) if args.data_dir else datasets.default_data_dir()
    out = Path(args.out or "runs/transfer_kth")
    progress = not args.no_progress
    try:
        env = pipeline.load_kth(data_dir, settings)
    except ValueError as err:
        parser.exit(2, f"transfer_kth: {err}\n")
    source = pipeline.data_source(data_dir)
    runs = {r: priors_dir / "priors" / f"{r:g}" for r in settings.resolutions}
    try:
        priors = pipeline.map_priors(runs, env, out, settings, expected_net=trained_net, progress=progress)
    except ValueError as err:
        parser.exit(2, f"transfer_kth: {err}\n")
    curves = pipeline.evaluate(env, priors, settings)
    record = pipeline.curves_record(env, curves, settings, source, priors) | {"priors_from": str(priors_dir)}
    pipeline.write_json(out / "curves_kth.json", record)
    records = {env.name: record}
    atc_curves = priors_dir / "curves_atc.json"
    if atc_curves.is_file():
        records = {"ATC-S": json.loads(atc_curves.read_text())} | records
    pipeline.fig3(records, out / "fig3.png")
    table = pipeline.write_table(out, records)
    best = pipeline.best_prior(curves)
    pipeline.fig4(env, best, priors[best], settings, out / "fig4_kth.png")
    files = ["curves_kth.json", "fig3.png", "table1.md", "table1.json", "fig4_kth.png", "prior_kth_*.npz/png"]
    print(pipeline.summary(f"transfer_kth: {env.label}", settings, source, table, out, files))
    return record


if __name__ == "__main__":
    main()
