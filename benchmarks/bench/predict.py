"""The benchmark's prediction section: sampled futures for a THÖR3-sized room, every walls rule, and the client's
step over locations."""

from __future__ import annotations

import jax
import numpy as np

from benchmarks.bench.measure import row, timed
from bff_jax.cliff_maps import cliff_from_probabilities
from bff_jax.grid import Grid
from bff_jax.io.maps import OccupancyMap
from bff_jax.predict.rollout import WALLS, cliff_motion_map, motion_map, rollout


def bench_predict(args) -> tuple[list[dict], dict]:
    """`args.predict_people` people x 20 samples x 12 s at 0.4 s steps over a 24 x 23 m room at 1 m cells, its
    walls at 0.01 m pixels (THÖR3's sizes), after compilation; one row per walls rule, and one for the client's
    step over the same map as locations (a location per cell, radius 1 m, walls drawn again)."""
    rng = np.random.default_rng(0)
    grid = Grid((-11.0, -10.0), 1.0, (24, 23))
    probabilities = rng.dirichlet(np.ones(8), grid.shape).astype(np.float32)
    occupied = np.zeros((2350, 2300), bool)
    occupied[:, :40] = occupied[:, -40:] = occupied[:40] = occupied[-40:] = True
    occupied[1000:1100, 1000:1200] = True
    occupancy = OccupancyMap.from_occupied(occupied, (-11.0, -10.0), 0.01)
    mod = motion_map(probabilities, grid, occupancy)
    locations = cliff_motion_map(cliff_from_probabilities(probabilities, grid), 1.0, occupancy)
    people = args.predict_people
    start = np.column_stack([rng.uniform(-9, 10, people), rng.uniform(-8, 11, people)])
    speed, heading = rng.uniform(0.5, 1.5, people), rng.uniform(0, 2 * np.pi, people)
    rows = []
    runs = [(f"walls {walls}", mod, walls) for walls in WALLS] + [("locations, walls resample", locations, "resample")]
    for name, m, walls in runs:
        first, steady, peak, _ = timed(
            lambda m=m, walls=walls: rollout(
                jax.random.key(0),
                m,
                np.arange(people),
                start,
                speed,
                heading,
                steps=30,
                samples=20,
                dt=0.4,
                walls=walls,
            ),
            args.repeats,
        )
        rows.append(row(f"predict: {people} people x 20 samples x 30 steps, {name}", first, steady, peak))
    return rows, {"people": people, "samples": 20, "steps": 30}
