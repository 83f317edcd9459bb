"""Floor fields: transition counts per cell and direction, in one vectorized pass."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from bff_jax._checks import check_counts, check_k, check_points, check_real, check_sizes, is_traced, scalar
from bff_jax.directions import direction_bins
from bff_jax.errors import InputError
from bff_jax.grid import Grid, check_grid


def _flat_index(grid: Grid, cells, angles, k: int):  # cells: `Grid.cell_index`, found outside the jit
    row, col, inside = cells
    flat = (row * grid.shape[1] + col) * k + direction_bins(angles, k)
    return flat.ravel(), inside.ravel()


@functools.partial(jax.jit, static_argnames=("grid", "k"))
def _transition_counts(grid: Grid, cells, angles, k: int):
    flat, inside = _flat_index(grid, cells, angles, k)
    counts = jnp.zeros(grid.n_cells * k, jnp.int32).at[flat].add(inside.astype(jnp.int32))
    return counts.reshape(*grid.shape, k)


def transition_counts(grid: Grid, x, y, angles, k: int = 8):
    """Counts q[row, col, i] of observations per cell and direction bin.

    Args:
      grid: the cells.
      x, y: (n,) metres; angles: (n,) radians. Finite values only.
      k: direction bins.

    Returns:
      (rows, cols, k) int32; observations outside the grid are not counted
      (see `count_outside`).
    """
    check_grid(grid)
    k = check_k(k)
    check_points(x, y, angles)
    if not is_traced(x, y, angles):
        x, y, angles = (np.asarray(v) for v in (x, y, angles))
    return _transition_counts(grid, grid.cell_index(x, y), angles, k)


def pad_off_grid(grid: Grid, x, y, angles, multiple: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """NumPy x, y, angles padded to a multiple of `multiple` with points left of the grid.

    The padding is never counted, so counts are unchanged; it lets jitted
    counting see a few shapes (streamed chunks) or split evenly (devices).
    The padding lies far enough left to stay off the grid once rounded to
    the coordinates' dtype (float32 next to a UTM origin); integer
    coordinates are padded as float64.
    """
    x, y, angles = (np.asarray(a) for a in (x, y, angles))
    pad = -x.size % multiple
    dtype = x.dtype if np.issubdtype(x.dtype, np.floating) else np.float64
    ox, res = grid.origin[0], grid.resolution
    left = ox - max(res, 1.0, abs(ox) * 2.0**-8)  # past float16's and float32's rounding of ox
    return (
        np.concatenate([x, np.full(pad, left, dtype)]),
        np.concatenate([y, np.full(pad, grid.origin[1], np.result_type(y.dtype, dtype))]),
        np.concatenate([angles, np.zeros(pad, angles.dtype)]),
    )


def count_outside(grid: Grid, x, y) -> int:
    """Number of points outside the grid (one jitted pass, coordinates taken relative to the origin first)."""
    check_grid(grid)
    check_real(x, "x")
    check_real(y, "y")
    if np.shape(x) != np.shape(y):
        raise InputError(f"x, y: must have one shape, got {np.shape(x)} and {np.shape(y)}")
    if np.size(x) == 0:
        return 0
    _, _, inside = grid.cell_index(x, y)
    return int(np.size(inside) - np.count_nonzero(np.asarray(inside)))


@functools.partial(jax.jit, static_argnames=("grid", "k"))
def _cumulative_counts(grid: Grid, cells, angles, sizes, index_offset, k: int):
    flat, inside = _flat_index(grid, cells, angles, k)
    n_sizes = sizes.shape[0]
    obs_index = index_offset + jnp.arange(flat.shape[0])
    # Observation j is among the first n_t for every n_t > j: bucket it at the first such t.
    bucket = jnp.searchsorted(sizes, obs_index, side="right")
    size = grid.n_cells * k
    target = bucket * size + flat
    per_bucket = jnp.zeros((n_sizes + 1) * size, jnp.int32).at[target].add(inside.astype(jnp.int32))
    per_bucket = per_bucket.reshape(n_sizes + 1, *grid.shape, k)
    return jnp.cumsum(per_bucket[:n_sizes], axis=0, dtype=jnp.int32)


def cumulative_counts(grid: Grid, x, y, angles, sizes, k: int = 8, index_offset: int = 0):
    """Counts of the first n_t observations (file order) for every sample size n_t.

    One scatter-add over all observations, then a cumulative sum over the
    sizes. For a file streamed in parts, call once per part with
    `index_offset` = rows before it and add the results.

    Args:
      grid: the cells.
      x, y: (n,) metres; angles: (n,) radians.
      sizes: (T,) non-decreasing ints >= 0, numbers of observations n_t
        (e.g. `sample_sizes(n)`).
      k: direction bins.
      index_offset: file index of the first observation given.

    Returns:
      (T, rows, cols, k) int32.
    """
    check_grid(grid)
    k = check_k(k)
    check_points(x, y, angles)
    if not is_traced(sizes):
        sizes = check_sizes(sizes)
    if not is_traced(index_offset):
        index_offset = int(
            scalar(index_offset, "index_offset", lambda v: v == int(v) and 0 <= v < 2**31, "a row index from 0 to 2^31")
        )
        if index_offset + np.size(x) > 2**31 - 1:
            raise InputError(
                f"index_offset: {index_offset:,} + {np.size(x):,} observations pass the int32 row indices (2^31 - 1)"
            )
    if not is_traced(sizes, index_offset):  # a size past the last row counts every row: as int32, the same
        sizes = np.minimum(sizes, index_offset + np.size(x))
    sizes = jnp.asarray(sizes, jnp.int32)
    return _cumulative_counts(grid, grid.cell_index(x, y), angles, sizes, index_offset, k)


def floor_field(counts):
    """The floor field d = q / N per cell; cells without observations are all 0.

    Args:
      counts: (..., k) counts.

    Returns:
      (..., k) float; rows sum to 1 where N > 0 and to 0 ("no model") elsewhere.
    """
    if not is_traced(counts):
        check_counts(counts)
    q = jnp.asarray(counts)
    if not jnp.issubdtype(q.dtype, jnp.floating) or jnp.finfo(q.dtype).bits < 32:  # a float16 sum overflows
        q = q.astype(jnp.result_type(jnp.float32, float))
    n = q.sum(axis=-1, keepdims=True)
    return jnp.where(n > 0, q / jnp.where(n > 0, n, 1), 0)
