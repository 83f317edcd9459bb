"""Real pedestrians: train a prior on one ETH scene, evaluate on the other, and the mall priors on both.

python -m experiments.transfer_eth --data-dir ../shared/data/ewap [--train-scene hotel] [--test-scene eth]
       [--chunk 200] [--priors RUN] [--preset ...] [--out runs/transfer_eth]

Writes each scene's world-frame map (ROS YAML + PGM) and a PNG of it, the
curves of the transferred prior on the test scene (JSON, Fig. 3), a
Table-I-style table with the mall's priors on both real scenes at n = 0
(simulation to reality), and Fig. 4.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from bff_jax import ewap, pipeline, plots, presets
from bff_jax.maps import write_ros_map
from bff_jax.nets import NetConfig
from experiments.transfer_kth import choose_priors, complete_run

# Ground outside the camera's view is unknown; treat it as free, like ground outside a map.
UNKNOWN_AS = 0.0


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    presets.add_arguments(parser, training=True)
    parser.add_argument("--train-scene", default="hotel", choices=("eth", "hotel"))
    parser.add_argument("--test-scene", default="eth", choices=("eth", "hotel"))
    parser.add_argument("--priors", help="a train_atc results folder with mall priors (default: runs/train_atc, else the shipped ones)")
    parser.set_defaults(chunk=200)
    args = parser.parse_args(argv)
    if args.data_dir is None:
        parser.error("--data-dir is required: the folder holding seq_eth/ and seq_hotel/")
    try:
        settings, why = presets.settings_from_args(args)
    except ValueError as err:
        parser.error(str(err))
    print(why)
    out = Path(args.out or "runs/transfer_eth")
    progress = not args.no_progress
    try:
        scenes = {n: ewap.load_scene(args.data_dir, f"seq_{n}") for n in {args.train_scene, args.test_scene, "eth", "hotel"}}
    except ValueError as err:
        parser.exit(2, f"transfer_eth: {err}\n")
    envs = {n: pipeline.ewap_environment(s, settings) for n, s in scenes.items()}
    for name, scene in scenes.items():
        write_ros_map(scene.occupancy, out / "maps" / f"{name}.yaml")
        plots.save_figure(plots.scene_figure(scene.occupancy, envs[name].fit, envs[name].label), out / f"scene_{name}.png")
    source = {"kind": "real", "path": str(args.data_dir), "dataset": "ETH walking pedestrians (EWAP)",
              "dropped_stationary": {n: e.fit.n_dropped for n, e in envs.items()}}
    train_env, test_env = envs[args.train_scene], envs[args.test_scene]
    pipeline.write_json(out / "settings.json", settings.to_dict() | {"data_source": source, "unknown_as": UNKNOWN_AS})
    runs = {}
    for resolution in settings.resolutions:
        runs[resolution] = out / "priors" / f"{resolution:g}"
        # Only two scenes: validate on the training scene itself so the test scene stays unseen.
        pipeline.train_prior(train_env.occupancy, train_env.grid, train_env.fit, train_env.fit, resolution, settings,
                             runs[resolution], progress, unknown=UNKNOWN_AS)
    priors = pipeline.map_priors(runs, test_env, out, settings, expected_net=settings.net, progress=progress,
                                 unknown=UNKNOWN_AS, tag=f" {train_env.name}")
    curves = pipeline.evaluate(test_env, priors, settings)
    record = pipeline.curves_record(test_env, curves, settings, source, priors) | {"trained_on": train_env.name}
    pipeline.write_json(out / f"curves_{test_env.name}.json", record)
    pipeline.fig3({test_env.name: record}, out / "fig3.png")
    best = pipeline.best_prior(curves)
    pipeline.fig4(test_env, best, priors[best], settings, out / f"fig4_{test_env.name}.png")

    records = {test_env.name: record}
    mall_dir, chosen = choose_priors(args.priors)
    if complete_run(mall_dir):
        mall = json.loads((mall_dir / "settings.json").read_text())
        mall_settings = dataclasses.replace(settings, net=NetConfig.from_dict(mall["net"]), max_n=0)
        mall_runs = {r: mall_dir / "priors" / f"{r:g}" for r in mall["resolutions"]}
        for name, env in envs.items():
            maps = pipeline.map_priors(mall_runs, env, out, mall_settings, progress=progress, unknown=UNKNOWN_AS, tag=" mall")
            sim = pipeline.curves_record(env, pipeline.evaluate(env, maps, mall_settings), mall_settings, source, maps)
            key = f"{name} (mall priors)"
            records[key] = sim | {"priors_from": str(mall_dir)}
            pipeline.write_json(out / f"curves_{name}_mall_priors.json", records[key])
    else:
        print(f"no mall priors found ({chosen}: {mall_dir}); skipping simulation to reality")
    table = pipeline.write_table(out, records)
    files = [f"curves_{test_env.name}.json", "fig3.png", "table1.md", "table1.json", f"fig4_{test_env.name}.png", "maps/", "scene_*.png"]
    print(pipeline.summary(f"transfer_eth: {train_env.name} -> {test_env.name}", settings, source, table, out, files))
    return records


if __name__ == "__main__":
    main()
