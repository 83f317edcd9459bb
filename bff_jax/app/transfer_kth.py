"""Apply trained priors to the unseen environment (KTH): prior maps, curves, Table I, Fig. 3 and 4."""

from __future__ import annotations

import json
from pathlib import Path

from bff_jax.app import pipeline
from bff_jax.app.rundir import RunDir, choose_priors
from bff_jax.app.settings import Settings
from bff_jax.io import datasets

DEFAULT_OUT = Path("runs/transfer_kth")


def run(
    settings: Settings,
    workdir: str | Path,
    priors: str | Path | None = None,
    data_dir: str | Path | None = None,
    preset_given: bool = False,
    progress: bool = True,
) -> dict:
    """Map the priors of a train_atc run over KTH and score them; returns the curves record.

    Args:
      settings: evaluation settings; the network, training settings and
        resolutions are taken from the priors' run (`RunDir.settings_for_priors`).
      workdir: the results folder.
      priors: a run folder or `pretrained:<name>` (default: runs/train_atc
        when complete, else the shipped set of `rundir.default_pretrained`).
      preset_given: the user chose the preset; a network other than the priors' is then refused.
    """
    source_run, chosen = choose_priors(priors)
    settings = source_run.settings_for_priors(settings, preset_given)
    print(f"priors: {chosen} ({source_run.path}), trained with the {settings.preset} preset")
    data_dir = Path(data_dir) if data_dir else datasets.default_data_dir()
    out = RunDir(Path(workdir))
    env = pipeline.load_kth(data_dir, settings)
    source = pipeline.data_source(data_dir)
    networks = source_run.prior_dirs(settings.resolutions)
    maps = pipeline.map_priors(networks, env, out, settings.net.k, expected_net=settings.net, progress=progress)
    curves = pipeline.evaluate(env, maps, settings)
    record = pipeline.curves_record(env, curves, settings, source, maps) | {"priors_from": str(source_run.path)}
    written = [out.write_json(out.curves_file("kth"), record)]
    records = {env.name: record}
    if source_run.curves_file("atc").is_file():
        records = {"ATC-S": json.loads(source_run.curves_file("atc").read_text())} | records
    written.append(pipeline.fig3(records, out.fig3_file))
    table = pipeline.write_table(out, records)
    best = pipeline.best_prior(curves)
    written += [*out.table_files, pipeline.fig4(env, best, maps[best], settings, out.fig4_file("kth"))]
    written += [out.prior_map_file(env.name, r) for r in networks]
    print(pipeline.summary(f"transfer_kth: {env.label}", settings, source, table, out, written))
    return record
