"""Small generated scenes: a T-junction map and walkers along routes (demo, tests, benchmarks).

These walkers follow polylines with noise; they are not a pedestrian model.
"""

from __future__ import annotations

import numpy as np

from bff_jax.maps import OccupancyMap
from bff_jax.tracks import Tracks, motion_angles_from_positions

# A T-junction: a 24 m east-west corridor (y in [6, 10]) and a 4 m wide
# corridor going south from its middle (x in [10, 14]), walls 0.5 m thick.
T_JUNCTION_SIZE_M = (24.0, 16.0)
T_JUNCTION_ROUTES = {
    "west-east": [(0.5, 8.0), (23.5, 8.0)],
    "east-west": [(23.5, 8.0), (0.5, 8.0)],
    "south-west": [(12.0, 0.5), (12.0, 8.0), (0.5, 8.0)],
    "south-east": [(12.0, 0.5), (12.0, 8.0), (23.5, 8.0)],
    "west-south": [(0.5, 8.0), (12.0, 8.0), (12.0, 0.5)],
    "east-south": [(23.5, 8.0), (12.0, 8.0), (12.0, 0.5)],
}


def t_junction_map(resolution: float = 0.05) -> OccupancyMap:
    """The T-junction as an occupancy map with origin (0, 0)."""
    width, height = T_JUNCTION_SIZE_M
    cols, rows = round(width / resolution), round(height / resolution)
    x = (np.arange(cols) + 0.5) * resolution
    y = (np.arange(rows) + 0.5) * resolution
    xx, yy = np.meshgrid(x, y)
    corridor = (yy >= 6.0) & (yy <= 10.0)
    branch = (xx >= 10.0) & (xx <= 14.0) & (yy <= 10.0)
    return OccupancyMap.from_occupied(~(corridor | branch), origin=(0.0, 0.0), resolution=resolution)


def walk_routes(
    routes: dict[str, list[tuple[float, float]]],
    weights: dict[str, float],
    n_people: int,
    seed: int,
    dt: float = 0.5,
    speed_mean: float = 1.3,
    speed_sd: float = 0.2,
    lateral_sd: float = 0.5,
    arrival_rate: float = 1.0,
) -> Tracks:
    """People walking along polyline routes at their own speed with a lateral offset.

    Args:
      routes: name -> waypoints (x, y) in metres.
      weights: name -> relative frequency of the route.
      n_people: number of people.
      seed: PRNG seed (same seed, same tracks).
      dt: sampling period in seconds.
      arrival_rate: people per second entering (Poisson).

    Returns:
      Tracks sorted by time, motion angles from consecutive positions.
    """
    rng = np.random.default_rng(seed)
    names = sorted(routes)
    p = np.array([weights.get(n, 0.0) for n in names], float)
    if p.sum() <= 0:
        raise ValueError("walk_routes: weights must give some route a positive weight")
    choice = rng.choice(len(names), size=n_people, p=p / p.sum())
    starts = np.cumsum(rng.exponential(1.0 / arrival_rate, n_people))
    cols = {"time": [], "person_id": [], "x": [], "y": [], "velocity": []}
    for person, (r, t0) in enumerate(zip(choice, starts)):
        pts = np.asarray(routes[names[r]], float)
        seg = np.diff(pts, axis=0)
        seg_len = np.linalg.norm(seg, axis=1)
        speed = max(0.3, rng.normal(speed_mean, speed_sd))
        s = np.arange(0.0, seg_len.sum(), speed * dt)
        idx = np.minimum(np.searchsorted(np.cumsum(seg_len), s, side="right"), len(seg) - 1)
        along = s - np.concatenate([[0.0], np.cumsum(seg_len)])[idx]
        direction = seg[idx] / seg_len[idx, None]
        normal = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
        offset = np.clip(rng.normal(0, lateral_sd), -1.5, 1.5) + 0.05 * rng.normal(size=len(s))
        xy = pts[idx] + direction * along[:, None] + normal * offset[:, None]
        cols["time"].append(t0 + np.arange(len(s)) * dt)
        cols["person_id"].append(np.full(len(s), person))
        cols["x"].append(xy[:, 0])
        cols["y"].append(xy[:, 1])
        cols["velocity"].append(np.full(len(s), speed))
    arrays = {k: np.concatenate(v) for k, v in cols.items()}
    order = np.argsort(arrays["time"], kind="stable")
    arrays = {k: v[order] for k, v in arrays.items()}
    angle = motion_angles_from_positions(arrays["person_id"], arrays["time"], arrays["x"], arrays["y"])
    keep = np.isfinite(angle)
    return Tracks(**{k: v[keep] for k, v in arrays.items()}, motion_angle=angle[keep], n_dropped=int((~keep).sum()))
