"""Apply trained priors to the unseen environment (KTH): prior maps, curves, Table I, Fig. 3 and 4."""

from __future__ import annotations

import json
from pathlib import Path

from bff_jax.io import datasets
from experiments.common import pipeline
from experiments.common.rundir import RunDir, choose_priors
from experiments.transfer_kth.config import Config


def run(config: Config, workdir: Path) -> dict:
    """Map the priors of a train_atc run over KTH and score them; returns the curves record.

    The network, training settings and resolutions are taken from the priors' run
    (`RunDir.settings_for_priors`); the preset sets the evaluation settings only.
    """
    source_run, chosen = choose_priors(config.priors)
    config = source_run.settings_for_priors(config)
    print(f"priors: {chosen} ({source_run.path}), trained with the {config.preset} preset")
    data_dir = Path(config.data_dir) if config.data_dir else datasets.default_data_dir()
    out = RunDir(workdir)
    env = pipeline.load_kth(data_dir, config)
    source = pipeline.data_source(data_dir)
    networks = source_run.prior_dirs(config.resolutions)
    maps = pipeline.map_priors(networks, env, out, config.net.k, expected_net=config.net, progress=config.progress)
    curves = pipeline.evaluate(env, maps, config)
    held, part = pipeline.heldout_record(env, maps, config)
    record = pipeline.curves_record(env, curves, config, source, maps) | {"priors_from": str(source_run.path)} | part
    written = [out.write_json(out.curves_file("kth"), record)]
    written.append(pipeline.heldout_figure({env.name: held}, {env.name: record}, out.heldout_figure_file))
    records = {env.name: record}
    if source_run.curves_file("atc").is_file():
        records = {"ATC-S": json.loads(source_run.curves_file("atc").read_text())} | records
    written.append(pipeline.fig3(records, out.fig3_file))
    table = pipeline.write_table(out, records)
    best = pipeline.best_prior(curves)
    written += [*out.table_files, pipeline.fig4(env, best, maps[best], config, out.fig4_file("kth"))]
    written += [out.prior_map_file(env.name, r) for r in networks]
    print(pipeline.summary(f"transfer_kth: {env.label}", config, source, table, out, written))
    return record
