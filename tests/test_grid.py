import jax
import numpy as np
import pytest

from bff_jax import Grid


def test_cell_index_convention():
    g = Grid((-42.0, -40.0), 1.0, (50, 80))
    row, col, inside = g.cell_index(
        np.array([-42.0, -41.5, 37.99, 38.0, -42.01]), np.array([-40.0, -38.2, 9.5, 0.0, 0.0])
    )
    np.testing.assert_array_equal(row[:3], [0, 1, 49])
    np.testing.assert_array_equal(col[:3], [0, 0, 79])
    np.testing.assert_array_equal(inside, [True, True, True, False, False])
    assert row.dtype == np.int32 and col.dtype == np.int32


def test_matches_floor_formula(rng):
    g = Grid((-58.9, -30.75), 0.5, (30, 40))
    x = rng.uniform(-65, -30, 300)
    y = rng.uniform(-35, -10, 300)
    row, col, inside = jax.jit(g.cell_index)(x, y)
    r = np.floor((y - g.origin[1]) / g.resolution)
    c = np.floor((x - g.origin[0]) / g.resolution)
    ok = (r >= 0) & (r < 30) & (c >= 0) & (c < 40)
    np.testing.assert_array_equal(inside, ok)
    np.testing.assert_array_equal(row[ok], r[ok])
    np.testing.assert_array_equal(col[ok], c[ok])


def test_centres_map_back_to_their_cells():
    g = Grid((1.0, 2.0), 0.25, (3, 5))
    cx, cy = g.cell_centres()
    assert cx.shape == (3, 5)
    row, col, inside = g.cell_index(cx, cy)
    assert inside.all()
    np.testing.assert_array_equal(row, np.repeat(np.arange(3)[:, None], 5, 1))
    np.testing.assert_array_equal(col, np.repeat(np.arange(5)[None], 3, 0))
    assert g.extent == (1.0, 2.25, 2.0, 2.75)


def test_covering():
    g = Grid.covering(0.0, 0.0, 10.2, 5.0, 1.0)
    assert g.shape == (5, 11)


@pytest.mark.parametrize(
    "args, message",
    [
        (((0, 0), 0.0, (2, 2)), "resolution"),
        (((0, 0), -1.0, (2, 2)), "resolution"),
        (((0, 0, 0), 1.0, (2, 2)), "origin"),
        (((float("nan"), 0), 1.0, (2, 2)), "origin"),
        (((0, 0), 1.0, (0, 2)), "shape"),
        (((0, 0), "a", (2, 2)), "numbers"),
        (((10**400, 0), 1.0, (2, 2)), "finite numbers"),
        (((1e308, 0), 1.0, (2, 2)), "its far corner lies 1e.308 m out"),
        (((0, 0), 1e300, (2, 2)), "far corner"),
        (((6e6, 0), 1e-12, (2, 2)), "too small for float64 to place their edges"),
    ],
)
def test_bad_grid(args, message):
    with pytest.raises(ValueError, match=message):
        Grid(*args)


@pytest.mark.parametrize("shape", [(2.7, 3), (2, True), ("2", 3)])
def test_fractional_or_odd_shapes_are_refused(shape):
    with pytest.raises(ValueError, match="shape"):
        Grid((0, 0), 1.0, shape)


@pytest.mark.parametrize("resolution", [0, -1, float("nan"), float("inf")])
def test_covering_needs_a_positive_resolution(resolution):
    with pytest.raises(ValueError, match="resolution"):
        Grid.covering(0, 0, 10, 10, resolution)


def test_covering_takes_numpy_numbers_and_refuses_empty_or_huge_grids():
    g = Grid.covering(np.float32(0.0), np.int64(0), np.float64(4.5), 2, np.float32(0.5))
    assert g.shape == (4, 9) and g.resolution == 0.5 and isinstance(g.origin[0], float)
    with pytest.raises(ValueError, match=r"the box from \(10, 10\) to \(0, 0\) is empty"):
        Grid.covering(10.0, 10.0, 0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="is empty"):
        Grid.covering(0.0, 0.0, 0.0, 5.0, 1.0)
    for resolution in (1e-7, 1e-300, 5e-324):
        with pytest.raises(ValueError, match="cells a grid may have; use larger cells"):
            Grid.covering(0.0, 0.0, 16.0, 20.0, resolution)
    with pytest.raises(ValueError, match="finite numbers"):
        Grid.covering(0.0, 0.0, 1.0, True, 1.0)
    with pytest.raises(ValueError, match="finite numbers"):
        Grid.covering(0.0, 0.0, 10**400, 1.0, 1.0)
    with pytest.raises(ValueError, match="x, y: must be real numbers"):
        g.cells([10**400], [0])
