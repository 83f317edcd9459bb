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
from bff_jax.app import pipeline
from bff_jax.app.rundir import RunDir, choose_priors
from bff_jax.app.settings import Settings
from bff_jax.io import ewap
from bff_jax.io.maps import write_ros_map

DEFAULT_OUT = Path("runs/transfer_eth")
DEFAULT_CHUNK = 200  # observations per curve step: the scenes hold 5,500 to 8,500 moving observations
# Ground outside the camera's view is unknown; treat it as free, like ground outside a map.
UNKNOWN_AS = 0.0


def run(
    settings: Settings,
    workdir: str | Path,
    data_dir: str | Path,
    train_scene: str = "hotel",
    test_scene: str = "eth",
    mall: str | Path | None = None,
    progress: bool = True,
) -> dict:
    """Train on `train_scene`, evaluate on `test_scene`, and a mall run's priors on both; the records.

    Args:
      settings: training and evaluation settings.
      workdir: the results folder.
      data_dir: the folder holding seq_eth/ and seq_hotel/.
      mall: a run folder or `pretrained:<name>` with mall priors (default:
        the shipped set of `rundir.default_pretrained`); skipped, with a line
        saying so, when it holds none.
    """
    for name, scene in (("train_scene", train_scene), ("test_scene", test_scene)):
        if scene not in ewap.SCENE_NAMES:
            raise ValueError(f"{name}: must be one of {', '.join(ewap.SCENE_NAMES)}, got {scene!r}")
    out = RunDir(Path(workdir))
    scenes = {n: ewap.load_scene(data_dir, f"seq_{n}") for n in ewap.SCENE_NAMES}
    envs = {n: pipeline.ewap_environment(s, settings) for n, s in scenes.items()}
    written = []
    for name, sc in scenes.items():
        written.append(write_ros_map(sc.occupancy, out.map_file(name)))
        fig = plots.scene_figure(sc.occupancy, envs[name].fit, envs[name].label)
        written.append(plots.save_figure(fig, out.scene_figure_file(name)))
    source = {
        "kind": "real",
        "path": str(data_dir),
        "dataset": "ETH walking pedestrians (EWAP)",
        "dropped_stationary": {n: e.fit.n_dropped for n, e in envs.items()},
    }
    train_env, test_env = envs[train_scene], envs[test_scene]
    written.append(out.write_settings(settings.to_dict() | {"data_source": source, "unknown_as": UNKNOWN_AS}))
    # Only two scenes: validate on the training scene itself so the test scene stays unseen.
    networks = pipeline.train_priors(
        out, train_env.occupancy, train_env.grid, train_env.fit, train_env.fit, settings, progress, unknown=UNKNOWN_AS
    )
    priors = pipeline.map_priors(
        networks,
        test_env,
        out,
        settings.net.k,
        expected_net=settings.net,
        progress=progress,
        unknown=UNKNOWN_AS,
        tag=f" {train_env.name}",
    )
    curves = pipeline.evaluate(test_env, priors, settings)
    record = pipeline.curves_record(test_env, curves, settings, source, priors) | {"trained_on": train_env.name}
    written.append(out.write_json(out.curves_file(test_env.name), record))
    written.append(pipeline.fig3({test_env.name: record}, out.fig3_file))
    best = pipeline.best_prior(curves)
    written.append(pipeline.fig4(test_env, best, priors[best], settings, out.fig4_file(test_env.name)))

    records = {test_env.name: record}
    mall_run, chosen = choose_priors(mall, latest_run=False)
    if mall_run.has_trained_priors():
        _, mall_net, _ = mall_run.trained()
        mall_settings = dataclasses.replace(settings, net=mall_net, max_n=0)
        for name, env in envs.items():
            maps = pipeline.map_priors(
                mall_run.prior_dirs(), env, out, mall_net.k, progress=progress, unknown=UNKNOWN_AS, tag=" mall"
            )
            sim = pipeline.curves_record(env, pipeline.evaluate(env, maps, mall_settings), mall_settings, source, maps)
            key = f"{name} (mall priors)"
            records[key] = sim | {"priors_from": str(mall_run.path)}
            written.append(out.write_json(out.curves_file(f"{name}_mall_priors"), records[key]))
    else:
        print(f"no mall priors found ({chosen}: {mall_run.path}); skipping the mall priors' rows")
    table = pipeline.write_table(out, records)
    written += list(out.table_files)
    title = f"transfer_eth: {train_env.name} -> {test_env.name}"
    print(pipeline.summary(title, settings, source, table, out, written))
    return records
