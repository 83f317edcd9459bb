import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bff_jax import bin_centres, bin_vectors, direction_bins

PI = math.pi


@pytest.mark.parametrize(
    "angle, expected",
    [
        (0.0, 0),
        (PI / 8, 1),
        (-PI / 8, 0),
        (15 * PI / 8, 0),
        (3 * PI / 8, 2),
        (PI / 8 - 1e-4, 0),
        (3 * PI / 8 - 1e-4, 1),
        (PI / 2, 2),
        (PI, 4),
        (-PI, 4),
        (2 * PI, 0),
        (-2 * PI, 0),
        (4 * PI + PI / 4, 1),
        (-PI / 2, 6),
        (13 * PI / 8, 7),
        (13 * PI / 8 - 1e-4, 6),
    ],
)
def test_bin_edges(angle, expected):
    assert int(direction_bins(np.array([angle]))[0]) == expected
    assert int(direction_bins(jnp.float32(angle))) == expected


def test_every_lower_edge_is_inclusive():
    k = 8
    edges = (np.arange(k) - 0.5) * 2 * PI / k
    np.testing.assert_array_equal(direction_bins(edges, k), np.arange(k))
    np.testing.assert_array_equal(direction_bins(edges - 1e-4, k), (np.arange(k) - 1) % k)


@pytest.mark.parametrize("k", [1, 4, 8, 16])
def test_matches_loop_on_random_angles(rng, k):
    angles = rng.uniform(-20, 20, 500)
    width = 2 * PI / k
    expected = [int(math.floor(((a % (2 * PI)) + width / 2) / width)) % k for a in angles]
    np.testing.assert_array_equal(direction_bins(angles, k), expected)


def test_shape_dtype_and_jit():
    angles = jnp.zeros((3, 4, 2))
    out = jax.jit(direction_bins, static_argnames="k")(angles, k=8)
    assert out.shape == (3, 4, 2) and out.dtype == jnp.int32


def test_integer_angles_accepted():
    assert int(direction_bins(np.array([3]))[0]) == int(direction_bins(np.array([3.0]))[0])


@pytest.mark.parametrize("k", [0, -1, 2.5, True])
def test_bad_k(k):
    with pytest.raises(ValueError, match="k must be a positive integer"):
        direction_bins(np.zeros(3), k)


def test_centres_and_vectors():
    np.testing.assert_allclose(bin_centres(4), [0, PI / 2, PI, 3 * PI / 2])
    v = bin_vectors(8)
    assert v.shape == (8, 2)
    np.testing.assert_allclose(v[2], [0, 1], atol=1e-12)
    np.testing.assert_array_equal(direction_bins(bin_centres(8)), np.arange(8))
