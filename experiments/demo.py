"""End-to-end demo of the Bayesian core on a generated T-junction.

python -m experiments.demo [--out runs/demo] [--alpha 5]

Two "days" of walkers: day 1 gives a prior (its floor field smoothed towards
uniform), day 2 is the test set. Writes the map (ROS YAML + PGM), both days
as curated CSV, the curves (JSON, PNG) and a map-of-dynamics figure.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import bff_jax
from bff_jax import plots, synthetic

DAY_WEIGHTS = {
    1: {"west-east": 3, "east-west": 3, "south-west": 2, "south-east": 1, "west-south": 1, "east-south": 2},
    2: {"west-east": 2, "east-west": 4, "south-west": 1, "south-east": 2, "west-south": 2, "east-south": 1},
}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/demo"))
    parser.add_argument("--alpha", type=float, default=5.0)
    parser.add_argument("--people", type=int, default=600)
    parser.add_argument("--chunk", type=int, default=500, help="observations per curve step")
    args = parser.parse_args(argv)

    occupancy = synthetic.t_junction_map()
    map_yaml = bff_jax.write_ros_map(occupancy, args.out / "map.yaml")
    for day, weights in DAY_WEIGHTS.items():
        tracks = synthetic.walk_routes(synthetic.T_JUNCTION_ROUTES, weights, args.people, seed=day)
        bff_jax.tracks.write_curated_csv(tracks, args.out / f"day{day}.csv", length_unit="mm")

    occupancy = bff_jax.read_ros_map(map_yaml)
    train = bff_jax.read_atc_subsampled(args.out / "day1.csv")
    test = bff_jax.read_atc_subsampled(args.out / "day2.csv")
    grid = bff_jax.Grid(occupancy.origin, 1.0, (16, 24))

    day1_counts = bff_jax.transition_counts(grid, train.x, train.y, train.motion_angle)
    prior = bff_jax.posterior(bff_jax.uniform_prior(8), day1_counts, 1.0)
    evaluation = (test.x, test.y, test.motion_angle)
    curves = bff_jax.likelihood_curves(
        grid, evaluation, evaluation, bff_jax.chunk_checkpoints(len(test), args.chunk), {"day-1 prior": prior}, args.alpha
    )
    (args.out / "curves.json").write_text(json.dumps(curves.to_dict(), indent=1))
    plots.save_figure(plots.curves_figure({"T-junction, day 2": curves}), args.out / "curves.png")

    n = min(2000, len(test))
    counts_n = bff_jax.transition_counts(grid, test.x[:n], test.y[:n], test.motion_angle[:n])
    gold = bff_jax.transition_counts(grid, *evaluation)
    panels = {
        "prior (day 1)": prior,
        f"BFF, n = {n}": bff_jax.posterior(prior, counts_n, args.alpha),
        f"FF, n = {n}": bff_jax.floor_field(counts_n),
        "gold standard (FF, all of day 2)": bff_jax.floor_field(gold),
    }
    fig = plots.map_of_dynamics_figure(panels, grid, occupancy, box=(4, 0, 20, 14))
    plots.save_figure(fig, args.out / "map_of_dynamics.png")

    print(f"day 1: {len(train)} observations, day 2: {len(test)} observations, grid {grid.shape} at 1 m")
    print(f"{'model':<24}{'L at n=0':>10}{'%':>8}")
    for name, row in curves.table(0).items():
        print(f"{name:<24}{row['L']:>10.4f}{row['percent']:>8.1f}")
    last = {name: float(v[-1]) for name, v in curves.values.items()}
    print(f"at n = {curves.n[-1]}: " + ", ".join(f"{k} {v:.4f}" for k, v in last.items()))
    print(f"wrote {args.out}/: map.yaml, day1.csv, day2.csv, curves.json, curves.png, map_of_dynamics.png")
    return curves


if __name__ == "__main__":
    main()
