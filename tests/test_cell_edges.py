"""One cell convention everywhere: points on and near cell edges land where the decimal numbers say."""

import math
from decimal import Decimal
from fractions import Fraction

import numpy as np
import pytest

from bff_jax.cliff_maps import mean_speeds
from bff_jax.effective_counts import people_per_cell
from bff_jax.floor_field import count_outside, cumulative_counts, transition_counts
from bff_jax.grid import Grid
from bff_jax.io.maps import OccupancyMap
from bff_jax.periods import period_counts

SHAPE = (12, 10)
CASES = {  # origin, cell side, dtype, offsets (metres) from each edge
    "decimal origin, float64": ((6.95, -3.35), 0.05, np.float64, (0.0, -1e-9, 1e-9, -1e-6, 1e-6)),
    "metre cells, float64": ((-2.0, 6.95), 1.0, np.float64, (0.0, -1e-9, 1e-9)),
    "decimal origin, float32": ((6.95, -3.35), 0.05, np.float32, (0.0, -1e-4, 1e-4, -1e-6, 1e-6)),
    "UTM-sized origin, float64": ((500_000.15, 6_000_000.35), 0.05, np.float64, (0.0, -1e-6, 1e-6)),
}


def _decimal(v, dtype) -> Fraction:
    """The number as written, the shortest decimal that reads back as this float64; a float32 at its exact
    binary value (it is widened exactly, and 13.95 in float32 is 13.9499998...)."""
    return Fraction(repr(float(v))) if dtype == np.float64 else Fraction(float(v))


def _edge(origin: float, j: int, res: float) -> float:
    """The float nearest the decimal edge origin + j res (its repr is the short decimal)."""
    return float(Decimal(repr(origin)) + j * Decimal(repr(res)))


def _points(origin, res, dtype, offsets):
    """Points on and beside every row and column edge (and one cell past each side), and the cell a plain
    loop over their decimal values gives each."""
    cols = SHAPE[1]
    xs, ys, want = [], [], []
    for j in range(-1, max(SHAPE) + 2):
        for d in offsets:
            i = j % cols  # a column edge paired with a row edge, so both axes are tried at once
            x = np.asarray(_edge(origin[0], i, res) + d, dtype)
            y = np.asarray(_edge(origin[1], j, res) + d, dtype)
            col = math.floor((_decimal(x, dtype) - _decimal(origin[0], np.float64)) / _decimal(res, np.float64))
            row = math.floor((_decimal(y, dtype) - _decimal(origin[1], np.float64)) / _decimal(res, np.float64))
            xs.append(x)
            ys.append(y)
            want.append((row, col))
    return np.array(xs, dtype), np.array(ys, dtype), np.array(want)


@pytest.fixture(params=list(CASES), scope="module")
def case(request):
    origin, res, dtype, offsets = CASES[request.param]
    grid = Grid(origin, res, SHAPE)
    return grid, *_points(origin, res, dtype, offsets)


def test_cell_index_matches_a_plain_loop_over_the_decimal_values(case):
    grid, x, y, want = case
    row, col, inside = (np.asarray(a) for a in grid.cell_index(x, y))
    expected_inside = (want[:, 0] >= 0) & (want[:, 0] < SHAPE[0]) & (want[:, 1] >= 0) & (want[:, 1] < SHAPE[1])
    np.testing.assert_array_equal(inside, expected_inside)
    np.testing.assert_array_equal(row[inside], want[inside, 0])
    np.testing.assert_array_equal(col[inside], want[inside, 1])
    assert row.dtype == col.dtype == np.int32 and inside.dtype == bool


def test_every_function_that_maps_points_to_cells_agrees(case):
    grid, x, y, want = case
    row, col, inside = (np.asarray(a) for a in grid.cell_index(x, y))
    per_cell = np.zeros(SHAPE, np.int64)
    np.add.at(per_cell, (row[inside], col[inside]), 1)
    angles = np.zeros(x.shape)
    np.testing.assert_array_equal(np.asarray(transition_counts(grid, x, y, angles)).sum(-1), per_cell)
    cumulative = np.asarray(cumulative_counts(grid, x, y, angles, np.array([x.size])))
    np.testing.assert_array_equal(cumulative[0].sum(-1), per_cell)
    periods = np.asarray(period_counts(grid, x, y, angles, np.zeros(x.size, np.int64), 1))
    np.testing.assert_array_equal(periods[0].sum(-1), per_cell)
    assert count_outside(grid, x, y) == int((~inside).sum())
    people = people_per_cell(grid, np.arange(x.size), x, y)
    np.testing.assert_array_equal(people, per_cell)
    label = 1.0 + want[:, 0] * SHAPE[1] + want[:, 1]  # each point's speed names the cell it belongs in
    speeds = mean_speeds(grid, x, y, angles, label)[..., 0]
    rows, cols = np.nonzero(per_cell)
    np.testing.assert_allclose(speeds[rows, cols], 1.0 + rows * SHAPE[1] + cols)
    image = OccupancyMap(np.zeros(SHAPE, np.int8), grid)  # one pixel a cell
    image_row, image_col = image.image_pixel(x, y)
    np.testing.assert_array_equal(image_row[inside], SHAPE[0] - 1 - want[inside, 0])
    np.testing.assert_array_equal(image_col[inside], want[inside, 1])


def test_cells_past_float32s_whole_numbers_are_exact():
    wide = Grid((0.0, 0.0), 1.0, (1, 2**25))  # a side over 2^24 cells: float32 would round the index
    x = np.array([2.0**24 + 1.5, 2.0**25 - 0.5])
    _, col, inside = wide.cell_index(x, np.full(2, 0.5))
    np.testing.assert_array_equal(np.asarray(col), [2**24 + 1, 2**25 - 1])
    assert np.asarray(inside).all()


def test_points_of_two_shapes_or_not_numbers_are_named():
    grid = Grid((0.0, 0.0), 1.0, (2, 2))
    with pytest.raises(ValueError, match=r"x, y: must have one shape, got \(3,\) and \(2,\)"):
        grid.cell_index(np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="x, y: must be real numbers"):
        grid.cell_index("a", "b")
