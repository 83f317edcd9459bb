"""How fast a floor field learns a scene: a measure that tells simulated crowds from real ones.

Upper bounds alone do not separate simulated scenes from real ones; how many
observations (and people) the floor field needs to come close to its upper
bound does. Scenes recorded at different rates are first brought to one rate
(`resample_index`) so that observation counts compare.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from bff_jax._checks import check_points, person_ids, real_array, scalar
from bff_jax.directions import direction_bins
from bff_jax.errors import InputError
from bff_jax.grid import Grid, check_grid

COMMON_PERIOD = 1.0  # seconds: the real ATC files' rate
SLACK = 0.1  # of a period: how early a sample may come and still open the next period


def resample_index(person_id, time, period: float = COMMON_PERIOD) -> np.ndarray:
    """Indices of each person's first observation in every `period` seconds since their first one, in time order.

    A person seen every 0.2 s keeps every fifth observation; data already at
    `period` or slower keeps (nearly) every row: a time up to `SLACK` periods
    before a boundary counts as on it, so the +-3 % jitter of a real 1 Hz
    tracker loses no rows. The indices are sorted by time (stable).

    Args:
      person_id, time: (n,) arrays.
    """
    period = scalar(period, "period", lambda v: v >= 1e-6, "positive seconds (at least 1e-6)")
    person_id, time = person_ids(person_id), real_array(time, "time")
    if person_id.shape != time.shape or time.ndim != 1:
        raise InputError(f"person_id, time: must be 1-D of equal length, got {person_id.shape} and {time.shape}")
    n = time.size
    if n == 0:
        return np.zeros(0, np.int64)
    order = np.lexsort((time, person_id))
    pid, t = person_id[order], time[order]
    new_person = np.ones(n, bool)
    new_person[1:] = pid[1:] != pid[:-1]
    start = np.maximum.accumulate(np.where(new_person, np.arange(n), 0))
    slot = np.floor((t - t[start]) / period + SLACK)  # float64: a long track in tiny periods passes int64
    keep = new_person.copy()
    keep[1:] |= slot[1:] != slot[:-1]
    rows = order[keep]
    return rows[np.argsort(time[rows], kind="stable")]


@dataclasses.dataclass(frozen=True)
class LearningSpeed:
    """How many observations (in time order) the floor field needs to reach `level` of its upper bound.

    Attributes:
      upper_bound: L of the floor field of all observations, on all of them.
      uniform: 1 / k.
      level: the fraction of the upper bound asked for.
      observations: the smallest n whose floor field reaches level * upper_bound.
      people: distinct people among those n observations.
      total_observations, total_people: the whole scene.
    """

    upper_bound: float
    uniform: float
    level: float
    observations: int
    people: int
    total_observations: int
    total_people: int

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _likelihoods_of(cell: np.ndarray, bins: np.ndarray, inside: np.ndarray, n: int, n_cells: int, k: int):
    """L on all observations of the floor field of the first n (missing cells and outside count 1/k)."""
    fit = np.bincount(cell[:n][inside[:n]] * k + bins[:n][inside[:n]], minlength=n_cells * k).reshape(n_cells, k)
    total = fit.sum(1)
    ff = np.divide(fit, total[:, None], out=np.full(fit.shape, 1.0 / k), where=total[:, None] > 0)
    score = np.where(inside, ff[cell, bins], 1.0 / k)
    return float(score.mean())


def learning_speed(grid: Grid, person_id, x, y, angles, level: float = 0.9, k: int = 8) -> LearningSpeed:
    """The smallest n at which the floor field of the first n observations reaches `level` of the upper bound.

    The observations are taken in the order given (sort by time first, as a
    robot collects them); each model is scored on all of them, with
    observations outside the grid or in cells without data counting 1/k.
    The crossing is found by scanning 64 sample sizes spaced evenly in log n,
    then bisecting the first bracket, so it is exact where L grows
    monotonically within that bracket.

    Args:
      grid: the floor field's cells.
      person_id, x, y, angles: (n,) arrays (metres, radians).
    """
    check_grid(grid)
    level = scalar(level, "level", lambda v: 0 < v <= 1, "must lie in (0, 1]")
    person_id = person_ids(person_id)
    check_points(x, y, angles)
    n = person_id.size
    if person_id.shape != np.shape(x):
        raise InputError(f"person_id: shape {person_id.shape}, the points {np.shape(x)}: one id per observation")
    if n == 0:
        raise InputError("no observations")
    row, col, inside = grid.cell_index(x, y)
    inside = np.asarray(inside)
    cell = np.where(inside, np.asarray(row, np.int64) * grid.shape[1] + np.asarray(col, np.int64), 0)
    bins = np.asarray(direction_bins(np.asarray(angles), k), np.int64)
    n_cells = grid.shape[0] * grid.shape[1]
    score = lambda m: _likelihoods_of(cell, bins, inside, m, n_cells, k)
    upper = score(n)
    target = level * upper
    sizes = np.unique(np.round(np.geomspace(1, n, 64)).astype(np.int64))
    lo, hi = 0, n
    for m in sizes:
        if score(int(m)) >= target:
            hi = int(m)
            break
        lo = int(m)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if score(mid) >= target else (mid, hi)
    return LearningSpeed(
        upper_bound=upper,
        uniform=1.0 / k,
        level=level,
        observations=hi,
        people=int(np.unique(person_id[:hi]).size),
        total_observations=n,
        total_people=int(np.unique(person_id).size),
    )
