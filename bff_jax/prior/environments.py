"""Training pairs from many environments, and sampling weights that keep big ones from dominating."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from bff_jax._checks import real_array, scalar
from bff_jax.errors import InputError
from bff_jax.grid import Grid
from bff_jax.io.maps import OccupancyMap
from bff_jax.prior.windows import training_pairs, window_scales


@dataclasses.dataclass(frozen=True)
class Environment:
    """One building's training material: its map, its floor-field grid and counts on it.

    Attributes:
      name: for messages and per-environment reports.
      occupancy: the map the windows come from.
      grid: the floor field's cells.
      counts: (rows, cols, k) observations per cell and direction on `grid`.
      unknown: the value the map's unknown cells take in the windows (1 occupied, 0 free).
    """

    name: str
    occupancy: OccupancyMap
    grid: Grid
    counts: np.ndarray
    unknown: float = 1.0


@dataclasses.dataclass(frozen=True)
class PairSet:
    """Training pairs of several environments, stacked.

    Attributes:
      windows: (n, size, size, channels) float32.
      targets: (n, k) float32 floor-field distributions.
      group: (n,) int32 index into `names` of each pair's environment.
      observations: (n,) int32 observations each target rests on.
      names: the environments, in order.
    """

    windows: np.ndarray
    targets: np.ndarray
    group: np.ndarray
    observations: np.ndarray
    names: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.targets.shape[0])

    def counts(self) -> np.ndarray:
        """(n, k) float32 observations per direction behind each target (the Dirichlet-multinomial loss's)."""
        return np.rint(self.targets * self.observations[:, None]).astype(np.float32)

    def sizes(self) -> dict[str, int]:
        """Pairs per environment."""
        counts = np.bincount(self.group, minlength=len(self.names))
        return dict(zip(self.names, (int(c) for c in counts)))


def pair_set(
    environments: Sequence[Environment],
    input_resolution: float,
    size: int = 64,
    min_count: int = 1,
    unknown: float | None = None,
    scales=(1,),
    inputs: tuple[str, ...] = ("occupancy",),
) -> PairSet:
    """(window, target) for every cell with at least `min_count` observations of every environment.

    Each environment's windows are cut from its own map at `input_resolution`
    m/px (a whole multiple of that map's resolution), one channel per entry
    of `scales` (`NetConfig.scales`) and map layer of `inputs` (`NetConfig.inputs`); unknown map cells
    take `unknown`, or None: each environment's own `Environment.unknown`.
    """
    if not environments:
        raise InputError("environments: none given")
    names = [e.name for e in environments]
    if len(set(names)) != len(names):
        raise InputError(f"environments: names must differ, got {names}")
    parts = []
    for i, env in enumerate(environments):
        try:
            scale = window_scales(input_resolution, env.occupancy.resolution, scales)
            windows, targets, cells = training_pairs(
                env.occupancy,
                env.grid,
                env.counts,
                scale,
                size,
                min_count,
                env.unknown if unknown is None else unknown,
                inputs,
            )
        except ValueError as err:
            raise InputError(f"environment {env.name!r}: {err}") from None
        observations = np.asarray(env.counts).sum(-1)[cells[:, 0], cells[:, 1]].astype(np.int32)
        parts.append((windows, targets, np.full(len(targets), i, np.int32), observations))
    return PairSet(
        windows=np.concatenate([p[0] for p in parts]),
        targets=np.concatenate([p[1] for p in parts]),
        group=np.concatenate([p[2] for p in parts]),
        observations=np.concatenate([p[3] for p in parts]),
        names=tuple(names),
    )


def _group(group) -> np.ndarray:
    group = np.asarray(group)
    if group.ndim != 1 or group.size == 0 or not np.issubdtype(group.dtype, np.integer) or (group < 0).any():
        raise InputError(
            f"group: must be a non-empty 1-D array of environment indices >= 0, got {group.dtype} {group.shape}"
        )
    return group


def balanced_weights(group: np.ndarray, power: float = 1.0) -> np.ndarray:
    """(n,) sampling weights 1 / (pairs of the pair's environment) ** power, summing to n.

    power 0 samples pairs uniformly (big environments dominate in proportion
    to their size); power 1 gives every environment the same share; between,
    an environment's share grows as size ** (1 - power).
    """
    group = _group(group)
    power = scalar(power, "power", lambda v: 0 <= v <= 1, "a number in [0, 1]")
    size = np.bincount(group)[group].astype(np.float64)
    w = size**-power
    return w * (group.size / w.sum())


CELL_WEIGHTS = ("none", "sqrt", "log")


def observation_weights(observations: np.ndarray, group: np.ndarray, kind: str = "none") -> np.ndarray:
    """(n,) factors that weigh cells by the observations their target rests on, within each environment.

    "sqrt" weighs a cell by sqrt(N), "log" by log(1 + N), "none" equally;
    each environment's factors average 1, so the balance between
    environments (`balanced_weights`) is kept. Multiply the two.
    """
    if kind not in CELL_WEIGHTS:
        raise InputError(f"cell weight: must be one of {', '.join(CELL_WEIGHTS)}, got {kind!r}")
    observations, group = real_array(observations, "observations"), _group(group)
    if observations.shape != group.shape or (observations < 0).any():
        raise InputError(f"observations: must be >= 0 with the shape of group {group.shape}, got {observations.shape}")
    if kind == "none":
        return np.ones_like(observations)
    f = np.sqrt(observations) if kind == "sqrt" else np.log1p(observations)
    mean = np.bincount(group, f) / np.maximum(np.bincount(group), 1)
    return f / np.where(mean[group] > 0, mean[group], 1.0)


def comparable_source(scene, counts: np.ndarray) -> dict:
    """What a network trained on a comparable registry scene (`registry.load_comparable`) must say of it:
    its registry entry (source, citation, terms) and sizes, given its (rows, cols, k) counts."""
    t = scene.tracks
    return scene.entry.to_dict() | {
        "observations": len(t),
        "people": int(np.unique(t.person_id).size),
        "dropped_standing": t.n_slow,
        "cells": int((np.asarray(counts).sum(-1) > 0).sum()),
    }


def comparable_environment(name: str, data_root, k: int = 8, cell: float = 1.0) -> tuple[Environment, dict]:
    """A real scene of the registry, made comparable (1 Hz, one standing rule), as a training environment
    on its `cell`-metre grid with every person's observations, and its `comparable_source` record."""
    from bff_jax.floor_field import transition_counts
    from bff_jax.io import registry

    scene = registry.load_comparable(name, data_root)
    grid, t = scene.grid(cell), scene.tracks
    counts = np.asarray(transition_counts(grid, t.x, t.y, t.motion_angle, k))
    env = Environment(name, scene.occupancy, grid, counts, scene.entry.unknown)
    return env, comparable_source(scene, counts)
