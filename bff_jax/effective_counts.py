"""Effective sample sizes: a person's consecutive observations of one cell are not independent draws.

A person walking through a cell is seen there several times (once a second
at 1 Hz), nearly always in the same direction, so N observations of a cell
carry far less evidence than N independent draws: empirical Bayes then
explains the apparent agreement within a cell with a tiny alpha. The
correction here keeps each cell's floor field d = q / N and counts the cell's
evidence as the number of distinct people seen in it:

    q_eff[c, i] = q[c, i] * P[c] / N[c],    N_eff[c] = P[c],

so the posterior mean (q_eff + alpha prior) / (P + alpha) weighs the data by
P / (P + alpha) instead of N / (N + alpha). Each person counts at most once
per cell (spread over the bins in proportion to the cell's counts).
"""

from __future__ import annotations

import numpy as np

from bff_jax._checks import check_counts, check_sizes, person_ids, real_array
from bff_jax.errors import InputError
from bff_jax.floor_field import transition_counts
from bff_jax.grid import Grid, check_grid


def people_per_cell(grid: Grid, person_id, x, y) -> np.ndarray:
    """(rows, cols) int32: distinct people with at least one observation in each cell (outside points ignored)."""
    check_grid(grid)
    person_id = person_ids(person_id)
    x, y = real_array(x, "x"), real_array(y, "y")
    if not (person_id.shape == x.shape == y.shape) or x.ndim != 1:
        raise InputError(f"person_id, x, y: must be 1-D of equal length, got {person_id.shape}, {x.shape}, {y.shape}")
    row, col, inside = (np.asarray(a) for a in grid.cell_index(x, y))
    cell = row.astype(np.int64) * grid.shape[1] + col
    _, codes = np.unique(person_id[inside], return_inverse=True)
    pairs = np.unique(np.stack([codes.ravel(), cell[inside]]), axis=1)
    people = np.bincount(pairs[1], minlength=grid.shape[0] * grid.shape[1])
    return people.reshape(grid.shape).astype(np.int32)


def cumulative_people_per_cell(grid: Grid, person_id, x, y, sizes) -> np.ndarray:
    """(T, rows, cols) int32: `people_per_cell` of the first n observations, for each n of `sizes`."""
    check_grid(grid)
    person_id = person_ids(person_id)
    x, y = real_array(x, "x"), real_array(y, "y")
    if not (person_id.shape == x.shape == y.shape):
        raise InputError(f"person_id, x, y: must be 1-D of equal length, got {person_id.shape}, {x.shape}, {y.shape}")
    sizes = check_sizes(sizes)
    if sizes.ndim != 1 or (sizes.size and (sizes.min() < 0 or sizes.max() > person_id.size)):
        raise InputError(f"sizes: must be 1-D, each in 0..{person_id.size}")
    row, col, inside = (np.asarray(a) for a in grid.cell_index(x, y))
    cell = np.where(inside, row.astype(np.int64) * grid.shape[1] + col, -1)
    _, codes = np.unique(person_id, return_inverse=True)
    key = codes.ravel().astype(np.int64) * (grid.shape[0] * grid.shape[1] + 1) + (cell + 1)
    _, first = np.unique(key, return_index=True)
    is_first = np.zeros(person_id.size, bool)
    is_first[first] = True
    is_first &= inside
    out = np.zeros((sizes.size, grid.shape[0] * grid.shape[1]), np.int32)
    for t, n in enumerate(sizes):
        out[t] = np.bincount(cell[:n][is_first[:n]], minlength=out.shape[1])
    return out.reshape(sizes.size, *grid.shape)


def effective_counts(counts, people) -> np.ndarray:
    """q * P / N per cell: counts (..., k) rescaled so that each cell's total is its number of people (...).

    Cells without observations stay zero. People must not exceed a cell's
    observations (each person seen in a cell was seen there at least once).
    """
    check_counts(counts)
    q = np.asarray(counts, np.float64)
    p = np.asarray(people)
    if p.shape != q.shape[:-1]:
        raise InputError(f"people: expected shape {q.shape[:-1]} (one number per cell), got {p.shape}")
    check_counts(p[..., None], "people")
    n = q.sum(-1)
    if np.any(p > n) or np.any((p == 0) & (n > 0)):
        raise InputError("people: every cell needs between 1 and N people where it has N > 0 observations, 0 elsewhere")
    scale = np.divide(p, n, out=np.zeros_like(n), where=n > 0)
    return q * scale[..., None]


def counts_by_person(grid: Grid, person_id, x, y, angles, k: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """(counts (rows, cols, k) int32, people (rows, cols) int32) of one set of observations."""
    counts = np.asarray(transition_counts(grid, x, y, angles, k))
    return counts, people_per_cell(grid, person_id, x, y)
