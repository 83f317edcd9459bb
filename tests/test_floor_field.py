import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import loop_counts, random_points

from bff_jax import Grid, count_outside, cumulative_counts, floor_field, transition_counts

GRID = Grid((-3.0, 2.0), 0.5, (6, 9))


@pytest.mark.parametrize("k", [4, 8])
def test_counts_match_loop(rng, k):
    x, y, a = random_points(rng, GRID, 2000)
    q = transition_counts(GRID, x, y, a, k)
    assert q.shape == (6, 9, k) and q.dtype == jnp.int32
    np.testing.assert_array_equal(q, loop_counts(GRID, x, y, a, k))
    assert count_outside(GRID, x, y) == 2000 - int(q.sum())


def test_counts_empty_and_jit(rng):
    q = transition_counts(GRID, np.zeros(0), np.zeros(0), np.zeros(0))
    assert q.shape == (6, 9, 8) and int(q.sum()) == 0
    x, y, a = random_points(rng, GRID, 100)
    jitted = jax.jit(lambda x, y, a: transition_counts(GRID, x, y, a))
    np.testing.assert_array_equal(jitted(x, y, a), transition_counts(GRID, x, y, a))


def test_cumulative_counts_match_prefixes(rng):
    x, y, a = random_points(rng, GRID, 1000)
    sizes = np.array([0, 1, 250, 250, 999, 1000])
    cum = cumulative_counts(GRID, x, y, a, sizes)
    assert cum.shape == (6, 6, 9, 8) and cum.dtype == jnp.int32
    for t, n in enumerate(sizes):
        np.testing.assert_array_equal(cum[t], loop_counts(GRID, x[:n], y[:n], a[:n], 8))


def test_cumulative_counts_streamed_parts_add_up(rng):
    x, y, a = random_points(rng, GRID, 900)
    sizes = np.arange(0, 901, 200)
    whole = cumulative_counts(GRID, x, y, a, sizes)
    parts = sum(
        cumulative_counts(GRID, x[s : s + 300], y[s : s + 300], a[s : s + 300], sizes, index_offset=s)
        for s in range(0, 900, 300)
    )
    np.testing.assert_array_equal(parts, whole)


@pytest.mark.parametrize("bad", [np.array([5, 2]), np.array([-1, 3]), np.array([0.5, 1.0]), np.array([])])
def test_bad_sizes(bad):
    with pytest.raises(ValueError, match="sizes"):
        cumulative_counts(GRID, np.zeros(3), np.zeros(3), np.zeros(3), bad)


def test_floor_field_normalises_and_marks_empty_cells():
    q = np.zeros((2, 2, 4), np.int32)
    q[0, 0] = [1, 3, 0, 0]
    d = floor_field(q)
    assert d.dtype == jnp.float32 and d.shape == (2, 2, 4)
    np.testing.assert_allclose(d[0, 0], [0.25, 0.75, 0, 0])
    np.testing.assert_array_equal(d[1], 0)


@pytest.mark.parametrize(
    "args, message",
    [
        ((np.zeros(3), np.zeros(4), np.zeros(3)), "same shape"),
        ((np.array([0.0, np.nan]), np.zeros(2), np.zeros(2)), "x: 1 values are NaN"),
        ((np.zeros(2), np.zeros(2), np.array([np.inf, 0])), "angles: 1 values"),
    ],
)
def test_bad_points(args, message):
    with pytest.raises(ValueError, match=message):
        transition_counts(GRID, *args)


def test_bad_grid_argument():
    with pytest.raises(ValueError, match="grid"):
        transition_counts((0, 0), np.zeros(1), np.zeros(1), np.zeros(1))


def test_utm_sized_coordinates_land_in_their_cells(rng):
    """A grid at UTM-like coordinates: cells as float64 arithmetic gives them (float32 put 22 % wrong)."""
    origin = (512_345.6, 5_012_345.7)
    grid = Grid(origin, 1.0, (40, 60))
    x = origin[0] + rng.uniform(0, 60, 5000)
    y = origin[1] + rng.uniform(0, 40, 5000)
    a = rng.uniform(-3, 3, 5000)
    np.testing.assert_array_equal(transition_counts(grid, x, y, a), loop_counts(grid, x, y, a, 8))
    sizes = np.array([0, 2500, 5000])
    cum = cumulative_counts(grid, x, y, a, sizes)
    np.testing.assert_array_equal(cum[1], loop_counts(grid, x[:2500], y[:2500], a[:2500], 8))
    assert count_outside(grid, x, y) == 0
