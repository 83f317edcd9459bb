import numpy as np
import pytest

from bff_jax import Grid, OccupancyMap
from bff_jax.prior.windows import occupancy_values, training_pairs, window_scale, windows_at


def loop_window(occupancy, x, y, scale, size):
    """Crop pixel by pixel (outside = free), then average scale x scale blocks."""
    values = occupancy_values(occupancy)
    span = size * scale
    c0 = int(round((x - occupancy.origin[0]) / occupancy.resolution - span / 2))
    r0 = int(round((y - occupancy.origin[1]) / occupancy.resolution - span / 2))
    crop = np.zeros((span, span))
    for i in range(span):
        for j in range(span):
            r, c = r0 + i, c0 + j
            if 0 <= r < values.shape[0] and 0 <= c < values.shape[1]:
                crop[i, j] = values[r, c]
    return crop.reshape(size, scale, size, scale).mean(axis=(1, 3))


def test_windows_match_loop(rng):
    occ = OccupancyMap.from_occupied(rng.random((37, 53)) < 0.3, origin=(-1.0, 2.0), resolution=0.1)
    x = np.array([0.0, 1.23, -3.0, 4.97, 10.0])
    y = np.array([2.0, 3.3, 2.5, 5.0, 20.0])  # the last one far outside: all free
    out = windows_at(occ, x, y, scale=3, size=8)
    assert out.shape == (5, 8, 8, 1) and out.dtype == np.float32
    for i in range(5):
        np.testing.assert_allclose(out[i, :, :, 0], loop_window(occ, x[i], y[i], 3, 8), atol=1e-6)
    assert out[4].max() == 0


def test_centre_pixel_covers_the_point_up_and_right():
    occ = np.zeros((100, 100), bool)
    occ[50, 50] = True  # pixel covering x in [5.0, 5.1), y in [5.0, 5.1)
    m = OccupancyMap.from_occupied(occ, resolution=0.1)
    w = windows_at(m, np.array([5.0]), np.array([5.0]), scale=1, size=16)
    assert w[0, 8, 8, 0] == 1 and w.sum() == 1


def test_unknown_pixels():
    m = OccupancyMap(np.full((4, 4), -1, np.int8), Grid((0, 0), 1.0, (4, 4)))
    assert windows_at(m, [2.0], [2.0], 1, 4).min() == 1.0
    assert windows_at(m, [2.0], [2.0], 1, 4, unknown=0.0).max() == 0.0


def test_window_scale():
    assert window_scale(0.4, 0.05) == 8 and window_scale(1.0, 0.05) == 20
    with pytest.raises(ValueError, match="whole multiple"):
        window_scale(0.33, 0.05)
    with pytest.raises(ValueError, match="whole multiple"):
        window_scale(0.01, 0.05)


def test_training_pairs(rng):
    occ = OccupancyMap.from_occupied(rng.random((40, 60)) < 0.2, resolution=0.05)
    grid = Grid((0.0, 0.0), 1.0, (2, 3))
    counts = np.zeros((2, 3, 8), np.int32)
    counts[0, 1] = [1, 0, 3, 0, 0, 0, 0, 0]
    counts[1, 2, 5] = 2
    w, t, cells = training_pairs(occ, grid, counts, scale=2, size=16)
    assert w.shape == (2, 16, 16, 1) and t.shape == (2, 8)
    np.testing.assert_array_equal(cells, [[0, 1], [1, 2]])
    np.testing.assert_allclose(t[0], [0.25, 0, 0.75, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(w[1], windows_at(occ, [2.5], [1.5], 2, 16)[0])
    with pytest.raises(ValueError, match="no cell"):
        training_pairs(occ, grid, counts, scale=2, size=16, min_count=10)
    with pytest.raises(ValueError, match="counts: expected shape"):
        training_pairs(occ, grid, counts[:1], scale=2, size=16)


def test_bad_points():
    m = OccupancyMap.from_occupied(np.zeros((4, 4), bool))
    with pytest.raises(ValueError, match="finite"):
        windows_at(m, [np.nan], [0.0], 1, 4)
    with pytest.raises(ValueError, match="equal length"):
        windows_at(m, [0.0, 1.0], [0.0], 1, 4)


@pytest.mark.parametrize("unknown", [float("nan"), -0.5, 2.0])
def test_unknown_must_be_between_0_and_1(unknown):
    occupancy = OccupancyMap.from_occupied(np.zeros((4, 4), bool))
    with pytest.raises(ValueError, match="unknown"):
        occupancy_values(occupancy, unknown)


def test_windows_that_would_not_fit_in_memory_are_refused():
    occupancy = OccupancyMap.from_occupied(np.zeros((200, 300), bool), resolution=0.05)
    with pytest.raises(ValueError, match=r"would need about [0-9.]+ GB, more than half of the"):
        windows_at(occupancy, [1.0], [1.0], scale=1000, size=64)  # 50 m/px windows on a 0.05 m/px map
    # THÖR's case: a 0.01 m/px map, 64 px windows at 1 m/px (scale 100) still fits.
    thor = OccupancyMap.from_occupied(np.zeros((1200, 1500), bool), resolution=0.01)
    assert windows_at(thor, [5.0], [5.0], scale=100, size=64).shape == (1, 64, 64, 1)


@pytest.mark.parametrize("size", [1, 2, 3, 4, 5])
def test_the_centre_pixel_starts_at_the_point_whatever_the_size_or_the_columns_parity(size):
    values = np.zeros((20, 20), np.int8)
    values[:, ::2] = 100  # occupied even columns
    occupancy = OccupancyMap(values, Grid((0.0, 0.0), 0.5, (20, 20)))
    cols = np.arange(6, 14)
    for x, col in ((cols * 0.5, cols), (cols * 0.5 + 0.25, cols + 1)):  # on column c's left edge; on its centre
        got = windows_at(occupancy, x, np.full(cols.size, 5.0), 1, size)[:, size // 2, size // 2, 0]
        np.testing.assert_array_equal(got, (col % 2 == 0).astype(np.float32))  # a tie goes to the next column
