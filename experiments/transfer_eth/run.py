"""Real pedestrians: train a prior on one ETH scene, evaluate it on the other, and the mall priors on both.

Writes each scene's world-frame map (ROS YAML + PGM) and a PNG of it, the
curves of the transferred prior on the test scene (JSON, Fig. 3), a
Table-I-style table with the mall's priors on both real scenes at n = 0
(simulation to reality), and Fig. 4.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from bff_jax import plots
from bff_jax.errors import ConfigError
from bff_jax.io import ewap
from bff_jax.io.maps import write_ros_map
from experiments.common import pipeline, scenes
from experiments.common.rundir import RunDir, choose_priors
from experiments.transfer_eth.config import Config

UNKNOWN_AS = scenes.EWAP_UNKNOWN_AS


def run(config: Config, workdir: Path) -> dict:
    """Train on `train_scene`, evaluate on `test_scene`, and a mall run's priors on both; the records."""
    if config.data_dir is None:
        raise ConfigError("data_dir is required: the folder holding seq_eth/ and seq_hotel/ (../shared/data/ewap)")
    out = RunDir(workdir)
    loaded = {n: ewap.load_scene(config.data_dir, f"seq_{n}") for n in ewap.SCENE_NAMES}
    envs = {n: scenes.ewap_environment(s, config) for n, s in loaded.items()}
    pipeline.check_networks_fit(config, [s.occupancy for s in loaded.values()])
    mall = choose_priors(config.priors, latest_run=False, unseen=frozenset(envs))
    written = []
    for name, sc in loaded.items():
        written.append(write_ros_map(sc.occupancy, out.map_file(name)))
        fig = plots.scene_figure(sc.occupancy, envs[name].fit, envs[name].label)
        written.append(plots.save_figure(fig, out.scene_figure_file(name)))
    source = {
        "kind": "real",
        "path": str(config.data_dir),
        "dataset": "ETH walking pedestrians (EWAP)",
        "dropped_stationary": {n: e.fit.n_dropped for n, e in envs.items()},
    }
    train_env, test_env = envs[config.train_scene], envs[config.test_scene]
    record = config.to_dict() | {"data_source": source, "unknown_as": UNKNOWN_AS}
    written.append(out.write_settings(record, (*pipeline.TRAINING_FIELDS, "data_source", "train_scene", "unknown_as")))
    # Only two scenes: validate on the training scene itself so the test scene stays unseen.
    networks = pipeline.train_priors(
        out,
        train_env.occupancy,
        train_env.grid,
        train_env.fit,
        train_env.fit,
        config,
        config.progress,
        unknown=UNKNOWN_AS,
    )
    priors = pipeline.map_priors(
        networks,
        test_env,
        out,
        config.net.k,
        expected_net=config.net,
        progress=config.progress,
        unknown=UNKNOWN_AS,
        tag=f" {train_env.name}",
    )
    curves = pipeline.evaluate(test_env, priors, config)
    held, part = pipeline.heldout_record(test_env, priors, config)
    record = pipeline.curves_record(test_env, curves, config, source, priors) | {"trained_on": train_env.name} | part
    written.append(out.write_json(out.curves_file(test_env.name), record))
    written.append(pipeline.heldout_figure({test_env.name: held}, {test_env.name: record}, out.heldout_figure_file))
    written.append(pipeline.fig3({test_env.name: record}, out.fig3_file))
    best = pipeline.best_prior(curves)
    written.append(pipeline.fig4(test_env, best, priors[best], config, out.fig4_file(test_env.name)))
    records = {test_env.name: record} | _mall_rows(config, mall, envs, source, out, written)
    table = pipeline.write_table(out, records)
    written += list(out.table_files)
    title = f"transfer_eth: {train_env.name} -> {test_env.name}"
    print(pipeline.summary(title, config, source, table, out, written))
    return records


def _mall_rows(config: Config, mall: tuple[RunDir, str], envs: dict, source: dict, out: RunDir, written: list) -> dict:
    """The mall priors (config.priors, else the default shipped set; `choose_priors`) on both scenes at n = 0."""
    mall_run, chosen = mall
    if not mall_run.has_trained_priors():
        print(f"no mall priors found ({chosen}: {mall_run.path}); skipping the mall priors' rows")
        return {}
    _, mall_net, _ = mall_run.trained()
    mall_settings = dataclasses.replace(config, net=mall_net, max_n=0)
    records = {}
    for name, env in envs.items():
        maps = pipeline.map_priors(
            mall_run.prior_dirs(), env, out, mall_net.k, progress=config.progress, unknown=UNKNOWN_AS, tag=" mall"
        )
        sim = pipeline.curves_record(env, pipeline.evaluate(env, maps, mall_settings), mall_settings, source, maps)
        key = f"{name} (mall priors)"
        records[key] = sim | {"priors_from": str(mall_run.path)}
        written.append(out.write_json(out.curves_file(f"{name}_mall_priors"), records[key]))
    return records
