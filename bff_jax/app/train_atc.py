"""Train the BFF priors on the mall (ATC) and evaluate them on its test day: curves, Fig. 3, Table I, Fig. 4.

Floor-field ground truth at 1 m from ATC-W (training day) and ATC-S (test
day, validation); one network per input resolution; then the curves of
BFF(prior, D[n]), BFF(uniform, D[n]) and FF(D[n]) on the whole of ATC-S.
"""

from __future__ import annotations

from pathlib import Path

from bff_jax.app import pipeline
from bff_jax.app.rundir import DEFAULT_TRAIN_RUN, RunDir
from bff_jax.app.settings import Settings
from bff_jax.io import datasets

DEFAULT_OUT = DEFAULT_TRAIN_RUN


def run(settings: Settings, workdir: str | Path, data_dir: str | Path | None = None, progress: bool = True) -> dict:
    """Train, map, score and write everything under `workdir`; resumes from its checkpoints. Returns the curves record.

    Raises ValueError for missing or malformed data and for checkpoints made
    with other settings.
    """
    data_dir = Path(data_dir) if data_dir else datasets.default_data_dir()
    out = RunDir(Path(workdir))
    env, train_day = pipeline.load_atc(data_dir, settings)
    source = pipeline.data_source(data_dir)
    written = [out.write_settings(settings.to_dict() | {"data_source": source})]
    try:
        networks = pipeline.train_priors(out, env.occupancy, env.grid, train_day, env.evaluation, settings, progress)
    except ValueError as err:
        raise ValueError(f"{err} (to start afresh, choose another --out or remove {out.path})") from None
    priors = pipeline.map_priors(networks, env, out, settings.net.k, expected_net=settings.net, progress=progress)
    curves = pipeline.evaluate(env, priors, settings)
    record = pipeline.curves_record(env, curves, settings, source, priors)
    written.append(out.write_json(out.curves_file("atc"), record))
    written.append(pipeline.fig3({env.name: record}, out.fig3_file))
    table = pipeline.write_table(out, {env.name: record})
    best = pipeline.best_prior(curves)
    written += [*out.table_files, pipeline.fig4(env, best, priors[best], settings, out.fig4_file("atc"))]
    written += [out.prior_map_file(env.name, r) for r in networks] + list(networks.values())
    print(pipeline.summary(f"train_atc: {env.label}", settings, source, table, out, written))
    return record
