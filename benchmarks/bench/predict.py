"""The benchmark's prediction section: sampled futures for a THÖR3-sized room, every walls rule."""

from __future__ import annotations

import jax
import numpy as np

from benchmarks.bench.measure import row, timed
from bff_jax.grid import Grid
from bff_jax.io.maps import OccupancyMap
from bff_jax.predict.rollout import WALLS, motion_map, rollout


def bench_predict(args) -> tuple[list[dict], dict]:
    """`args.predict_people` people x 20 samples x 12 s at 0.4 s steps over a 24 x 23 m room at 1 m cells, its
    walls at 0.01 m pixels (THÖR3's sizes), after compilation; one row per walls rule."""
    rng = np.random.default_rng(0)
    grid = Grid((-11.0, -10.0), 1.0, (24, 23))
    probabilities = rng.dirichlet(np.ones(8), grid.shape).astype(np.float32)
    occupied = np.zeros((2350, 2300), bool)
    occupied[:, :40] = occupied[:, -40:] = occupied[:40] = occupied[-40:] = True
    occupied[1000:1100, 1000:1200] = True
    mod = motion_map(probabilities, grid, OccupancyMap.from_occupied(occupied, (-11.0, -10.0), 0.01))
    people = args.predict_people
    start = np.column_stack([rng.uniform(-9, 10, people), rng.uniform(-8, 11, people)])
    speed, heading = rng.uniform(0.5, 1.5, people), rng.uniform(0, 2 * np.pi, people)
    rows = []
    for walls in WALLS:
        first, steady, peak, _ = timed(
            lambda walls=walls: rollout(
                jax.random.key(0),
                mod,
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
        rows.append(row(f"predict: {people} people x 20 samples x 30 steps, walls {walls}", first, steady, peak))
    return rows, {"people": people, "samples": 20, "steps": 30}
