"""Apply trained priors to the unseen environment (KTH): prior maps, curves, Table I, Fig. 3 and 4."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from bff_jax.app import pipeline
from bff_jax.app.rundir import RunDir
from bff_jax.app.settings import Settings
from bff_jax.io import datasets

OUTPUTS = ["curves_kth.json", "fig3.png", "table1.md", "table1.json", "fig4_kth.png", "prior_kth_*.npz/png"]


def trained_settings(priors: RunDir, settings: Settings, preset_given: bool) -> Settings:
    """The evaluation settings with the network, training settings, resolutions and preset of the priors' run.

    With `preset_given`, a preset whose network differs from the priors' is
    refused rather than silently replaced.
    """
    if not priors.has_trained_priors():
        raise ValueError(
            f"{priors.path} holds no trained priors (settings.json and priors/<resolution>/checkpoints); "
            "run experiments.train_atc first"
        )
    preset, net, train = priors.trained()
    if preset_given and settings.net != net:
        raise ValueError(
            f"the priors in {priors.path} were trained with another network configuration ({preset} preset: "
            f"{net}) than --preset {settings.preset} asks for; drop --preset to use theirs"
        )
    return dataclasses.replace(settings, net=net, train=train, resolutions=priors.resolutions(), preset=preset)


def run(
    settings: Settings, workdir: str | Path, priors: RunDir, data_dir: str | Path | None = None, progress: bool = True
) -> dict:
    """Map the priors of `priors` over KTH and score them (`settings` from `trained_settings`); the curves record."""
    data_dir = Path(data_dir) if data_dir else datasets.default_data_dir()
    out = RunDir(Path(workdir))
    env = pipeline.load_kth(data_dir, settings)
    source = pipeline.data_source(data_dir)
    maps = pipeline.map_priors(
        priors.prior_dirs(settings.resolutions), env, out, settings.net.k, expected_net=settings.net, progress=progress
    )
    curves = pipeline.evaluate(env, maps, settings)
    record = pipeline.curves_record(env, curves, settings, source, maps) | {"priors_from": str(priors.path)}
    out.write_json("curves_kth.json", record)
    records = {env.name: record}
    atc_curves = priors.curves_file("atc")
    if atc_curves.is_file():
        records = {"ATC-S": json.loads(atc_curves.read_text())} | records
    pipeline.fig3(records, out / "fig3.png")
    table = pipeline.write_table(out, records)
    best = pipeline.best_prior(curves)
    pipeline.fig4(env, best, maps[best], settings, out / "fig4_kth.png")
    print(pipeline.summary(f"transfer_kth: {env.label}", settings, source, table, out.path, OUTPUTS))
    return record
