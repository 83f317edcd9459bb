"""Helpers for tests: small generated scenes (a T-junction, an L-shaped corridor) and walkers along routes.

These walkers follow polylines with noise; they are not a pedestrian model.
`write_tiny_layout` writes them in the published BFF data layout, so the
experiments run end to end in seconds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from bff_jax.errors import InputError
from bff_jax.grid import Grid
from bff_jax.io import datasets
from bff_jax.io.maps import OccupancyMap, write_ros_map
from bff_jax.io.tracks import Tracks, write_curated_csv
from bff_jax.trajectories import motion_angles_from_positions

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
    routes: Mapping[str, list[tuple[float, float]]],
    weights: Mapping[str, float],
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
        raise InputError("walk_routes: weights must give some route a positive weight")
    choice = rng.choice(len(names), size=n_people, p=p / p.sum())
    starts = np.cumsum(rng.exponential(1.0 / arrival_rate, n_people))
    cols: dict[str, list[np.ndarray]] = {"time": [], "person_id": [], "x": [], "y": [], "velocity": []}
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


# An L-shaped corridor, the tiny layout's "unseen" environment.
L_CORRIDOR_ROUTES = {
    "west-north": [(0.5, 3.0), (17.0, 3.0), (17.0, 15.5)],
    "north-west": [(17.0, 15.5), (17.0, 3.0), (0.5, 3.0)],
}


def l_corridor_map(resolution: float = 0.05) -> OccupancyMap:
    """A 4 m wide corridor going east along y in [1, 5] then north along x in [15, 19]; 20 m x 16 m."""
    cols, rows = round(20.0 / resolution), round(16.0 / resolution)
    xx, yy = np.meshgrid((np.arange(cols) + 0.5) * resolution, (np.arange(rows) + 0.5) * resolution)
    free = ((yy >= 1) & (yy <= 5) & (xx <= 19)) | ((xx >= 15) & (xx <= 19) & (yy >= 1))
    return OccupancyMap.from_occupied(~free, origin=(0.0, 0.0), resolution=resolution)


def write_tiny_layout(out_dir, people: int = 150, seed: int = 0) -> Path:
    """A small data folder in the published BFF layout, for tests and smoke runs.

    ATC is the T-junction (two days with other route weights), KTH the L-shaped corridor.
    """
    out = Path(out_dir)
    atc, kth = datasets.ATC_GRID_ORIGIN, datasets.KTH_GRID_ORIGIN
    write_ros_map(_moved(t_junction_map(), atc), out / "ATC" / "localization_grid.yaml")
    weights = [
        {"west-east": 3, "east-west": 3, "south-west": 2, "south-east": 1, "west-south": 1, "east-south": 2},
        {"west-east": 2, "east-west": 4, "south-west": 1, "south-east": 2, "west-south": 2, "east-south": 1},
    ]
    for i, day in enumerate((datasets.ATC_TRAIN_DAY, datasets.ATC_TEST_DAY)):
        tracks = _shifted(walk_routes(T_JUNCTION_ROUTES, weights[i], people, seed=seed + i), atc)
        write_curated_csv(tracks, out / "ATC" / "subsampled" / f"atc-{day}_5.csv", length_unit="mm")
    write_ros_map(_moved(l_corridor_map(), kth), out / "KTH_track" / "map.yaml")
    tracks = _shifted(walk_routes(L_CORRIDOR_ROUTES, {"west-north": 1, "north-west": 1}, people, seed=seed + 2), kth)
    write_curated_csv(tracks, out / "KTH_track" / "kth_trajectory_data.csv", length_unit="m")
    return out


def _moved(occupancy: OccupancyMap, origin) -> OccupancyMap:
    return OccupancyMap(occupancy.values, Grid(origin, occupancy.resolution, occupancy.grid.shape))


def _shifted(tracks: Tracks, origin) -> Tracks:
    return dataclasses.replace(tracks, x=tracks.x + origin[0], y=tracks.y + origin[1])
