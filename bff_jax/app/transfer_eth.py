"""Real pedestrians: train a prior on one ETH scene, evaluate it on the other, and the mall priors on both.

Writes each scene's world-frame map (ROS YAML + PGM) and a PNG of it, the
curves of the transferred prior on the test scene (JSON, Fig. 3), a
Table-I-style table with the mall's priors on both real scenes at n = 0
(simulation to reality), and Fig. 4.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from bff_jax.app import pipeline, plots
from bff_jax.app.rundir import RunDir
from bff_jax.app.settings import Settings
from bff_jax.io import ewap
from bff_jax.io.maps import write_ros_map

# Ground outside the camera's view is unknown; treat it as free, like ground outside a map.
UNKNOWN_AS = 0.0
SCENES = ("eth", "hotel")


def run(
    settings: Settings,
    workdir: str | Path,
    data_dir: str | Path,
    train_scene: str = "hotel",
    test_scene: str = "eth",
    mall: RunDir | None = None,
    progress: bool = True,
) -> dict:
    """Train on `train_scene`, evaluate on `test_scene`, and the `mall` run's priors (if any) on both; the records."""
    for name, scene in (("train_scene", train_scene), ("test_scene", test_scene)):
        if scene not in SCENES:
            raise ValueError(f"{name}: must be one of {', '.join(SCENES)}, got {scene!r}")
    out = RunDir(Path(workdir))
    scenes = {n: ewap.load_scene(data_dir, f"seq_{n}") for n in SCENES}
    envs = {n: pipeline.ewap_environment(s, settings) for n, s in scenes.items()}
    for name, sc in scenes.items():
        write_ros_map(sc.occupancy, out / "maps" / f"{name}.yaml")
        plots.save_figure(plots.scene_figure(sc.occupancy, envs[name].fit, envs[name].label), out / f"scene_{name}.png")
    source = {
        "kind": "real",
        "path": str(data_dir),
        "dataset": "ETH walking pedestrians (EWAP)",
        "dropped_stationary": {n: e.fit.n_dropped for n, e in envs.items()},
    }
    train_env, test_env = envs[train_scene], envs[test_scene]
    out.write_settings(settings.to_dict() | {"data_source": source, "unknown_as": UNKNOWN_AS})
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
    out.write_json(f"curves_{test_env.name}.json", record)
    pipeline.fig3({test_env.name: record}, out / "fig3.png")
    best = pipeline.best_prior(curves)
    pipeline.fig4(test_env, best, priors[best], settings, out / f"fig4_{test_env.name}.png")

    records = {test_env.name: record}
    if mall is not None:
        _, mall_net, _ = mall.trained()
        mall_settings = dataclasses.replace(settings, net=mall_net, max_n=0)
        for name, env in envs.items():
            maps = pipeline.map_priors(
                mall.prior_dirs(), env, out, mall_net.k, progress=progress, unknown=UNKNOWN_AS, tag=" mall"
            )
            sim = pipeline.curves_record(env, pipeline.evaluate(env, maps, mall_settings), mall_settings, source, maps)
            key = f"{name} (mall priors)"
            records[key] = sim | {"priors_from": str(mall.path)}
            out.write_json(f"curves_{name}_mall_priors.json", records[key])
    table = pipeline.write_table(out, records)
    files = [
        f"curves_{test_env.name}.json",
        "fig3.png",
        "table1.md",
        "table1.json",
        f"fig4_{test_env.name}.png",
        "maps/",
        "scene_*.png",
    ]
    print(
        pipeline.summary(f"transfer_eth: {train_env.name} -> {test_env.name}", settings, source, table, out.path, files)
    )
    return records
