"""Train the BFF priors on the mall (ATC) and evaluate them on its test day: curves, Fig. 3, Table I, Fig. 4.

Floor-field ground truth at 1 m from ATC-W (training day) and ATC-S (test
day, validation); one network per input resolution; then the curves of
BFF(prior, D[n]), BFF(uniform, D[n]) and FF(D[n]) on the whole of ATC-S (the
paper's protocol), and beside them the held-out curves: the models' tracks'
people split alternately into pool and evaluation (ATC-S's with the default
`fit_on="test"`; with `fit_on="train"`, ATC-W's people are the pool and
ATC-S's the evaluation), scored with the log score.
"""

from __future__ import annotations

from pathlib import Path

from bff_jax.errors import ConfigError
from bff_jax.io import datasets
from experiments.common import pipeline
from experiments.common.rundir import RunDir
from experiments.train_atc.config import Config


def run(config: Config, workdir: Path) -> dict:
    """Train, map, score and write everything under `workdir`; resumes from its checkpoints. Returns the curves record.

    Raises InputError for missing or malformed data, ConfigError for
    checkpoints made with other settings.
    """
    data_dir = Path(config.data_dir) if config.data_dir else datasets.default_data_dir()
    out = RunDir(workdir)
    env, train_day = pipeline.load_atc(data_dir, config)
    source = pipeline.data_source(data_dir)
    pipeline.given_priors(config.priors)  # a refused --set priors leaves the work folder as it was
    pipeline.check_networks_fit(config, [env.occupancy])
    record = config.to_dict() | {"data_source": source}
    written = [out.write_settings(record, (*pipeline.TRAINING_FIELDS, "data_source"))]

    def train():
        try:
            return pipeline.train_priors(
                out, env.occupancy, env.grid, train_day, env.evaluation, config, config.progress
            )
        except ConfigError as err:
            raise ConfigError(f"{err} (to start afresh, choose another --workdir or remove {out.path})") from None

    networks, config = pipeline.trained_or_given(config.priors, train, config)
    priors = pipeline.map_priors(networks, env, out, config.net.k, expected_net=config.net, progress=config.progress)
    curves = pipeline.evaluate(env, priors, config)
    held, part = pipeline.heldout_record(env, priors, config)
    record = pipeline.curves_record(env, curves, config, source, priors) | part
    written.append(out.write_json(out.curves_file("atc"), record))
    written.append(pipeline.heldout_figure({env.name: held}, {env.name: record}, out.heldout_figure_file))
    written.append(pipeline.fig3({env.name: record}, out.fig3_file))
    table = pipeline.write_table(out, {env.name: record})
    best = pipeline.best_prior(curves)
    written += [*out.table_files, pipeline.fig4(env, best, priors[best], config, out.fig4_file("atc"))]
    written += [out.prior_map_file(env.name, r) for r in networks] + list(networks.values())
    print(pipeline.summary(f"train_atc: {env.label}", config, source, table, out, written))
    return record
