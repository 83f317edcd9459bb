import importlib

import numpy as np
import pytest
from helpers import random_points, random_prior

from bff_jax import Grid, Tracks, iter_curated_csv, likelihood_curves
from bff_jax.io.tracks import write_curated_csv
from bff_jax.streaming import stream_counts, stream_curves

GRID = Grid((0.0, 0.0), 1.0, (6, 8))


@pytest.fixture(scope="module")
def csv_file(tmp_path_factory):
    rng = np.random.default_rng(5)
    x, y, a = random_points(rng, GRID, 5000, margin=1.0)
    a = np.round(np.mod(a, 2 * np.pi), 4)  # radians in [0, 2 pi], as readers accept, stored exactly
    tracks = Tracks(
        time=np.arange(5000.0),
        person_id=np.arange(5000) // 50,
        x=np.round(x, 3),
        y=np.round(y, 3),
        velocity=np.ones(5000),
        motion_angle=a,
    )
    path = write_curated_csv(tracks, tmp_path_factory.mktemp("s") / "big.csv.gz", length_unit="m")
    return path, tracks


def test_streamed_curves_equal_in_memory(csv_file):
    path, tracks = csv_file
    chunks = list(iter_curated_csv(path, "m", chunk_bytes=4096))
    assert len(chunks) > 20
    prior = random_prior(np.random.default_rng(1), GRID.shape, 8)
    sizes = np.arange(0, 5001, 500)
    streamed, counts = stream_curves(iter(chunks), GRID, sizes, {"p": prior})
    data = (tracks.x, tracks.y, tracks.motion_angle)
    whole = likelihood_curves(GRID, data, data, sizes, {"p": prior})
    for name, v in whole.values.items():
        np.testing.assert_allclose(streamed.values[name], v, rtol=1e-6, err_msg=name)
    assert streamed.upper_bound == pytest.approx(whole.upper_bound)
    assert counts.n_observations == 5000 and counts.n_outside == whole.n_eval_outside
    assert counts.cumulative.dtype == np.int64


def test_stream_counts_errors(csv_file):
    path, _ = csv_file
    with pytest.raises(ValueError, match="sizes"):
        stream_counts(iter_curated_csv(path, "m"), GRID, [5, 1])
    with pytest.raises(ValueError, match="exceeds"):
        stream_curves(iter_curated_csv(path, "m"), GRID, [0, 10_000])
    with pytest.raises(ValueError, match="no observations"):
        stream_curves(iter([]), GRID, [0])


def test_chunks_of_many_lengths_compile_one_shape(csv_file):
    """Padding keeps the jitted counting to one shape for chunks under PAD_TO rows."""
    floor_field = importlib.import_module("bff_jax.floor_field")  # the package exports a function of that name
    path, _ = csv_file
    chunks = list(iter_curated_csv(path, "m", chunk_bytes=4096))
    assert len({len(c) for c in chunks}) > 3
    stream_counts(chunks[:1], GRID, [0, 10])
    before = floor_field._transition_counts._cache_size(), floor_field._cumulative_counts._cache_size()
    stream_counts(chunks, GRID, [0, 10, 5000])
    after = floor_field._transition_counts._cache_size(), floor_field._cumulative_counts._cache_size()
    assert after[0] == before[0]
    assert after[1] <= before[1] + 1  # a new number of sample sizes is a new shape, chunk lengths are not


def test_pad_off_grid_is_never_counted(rng):
    from bff_jax.floor_field import pad_off_grid, transition_counts

    x, y, a = random_points(rng, GRID, 37)
    px, py, pa = pad_off_grid(GRID, x, y, a, 16)
    assert px.shape == py.shape == pa.shape == (48,) and px.dtype == x.dtype
    np.testing.assert_array_equal(transition_counts(GRID, px, py, pa), transition_counts(GRID, x, y, a))


@pytest.mark.parametrize(
    ("grid", "x", "y"),
    [
        (Grid((-10.3, -10.3), 0.2, (120, 120)), np.array([0, 1, 2, 3]), np.array([0, 0, 1, 1])),  # int points
        (Grid((999_999.99, 0.0), 0.02, (5, 5)), np.full(3, 1_000_000.04, np.float32), np.full(3, 0.05, np.float32)),
    ],
)
def test_padding_stays_off_the_grid_for_integer_and_far_float32_points(grid, x, y):
    from bff_jax.floor_field import count_outside, pad_off_grid, transition_counts

    angles = np.zeros(x.size)
    padded = pad_off_grid(grid, x, y, angles, 16)
    assert count_outside(grid, *padded[:2]) == 16 - x.size + count_outside(grid, x, y)
    chunk = Tracks(
        time=np.arange(x.size, dtype=float),
        person_id=np.zeros(x.size, int),
        x=x,
        y=y,
        velocity=np.ones(x.size),
        motion_angle=angles,
    )
    streamed = stream_counts([chunk], grid, np.array([0, x.size]))
    np.testing.assert_array_equal(streamed.total, transition_counts(grid, x, y, angles))
    assert streamed.n_outside == count_outside(grid, x, y)
