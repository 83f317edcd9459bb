import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import transform_target, transform_window

from bff_jax import direction_bins
from bff_jax.prior.augment import augment

TRANSFORMS = list(itertools.product([False, True], [False, True], range(4)))
SIZE = 32


def blob_window(angle):
    """A window with one occupied pixel 10 px from the centre in direction `angle` (rows bottom-up)."""
    w = np.zeros((SIZE, SIZE, 1), np.float32)
    c = SIZE / 2 - 0.5
    w[round(c + 10 * math.sin(angle)), round(c + 10 * math.cos(angle))] = 1
    return w


def blob_direction(window):
    r, c = np.argwhere(window[..., 0] > 0)[0]
    centre = SIZE / 2 - 0.5
    return math.atan2(r - centre, c - centre)


@pytest.mark.parametrize("flip_x, flip_y, turns", TRANSFORMS)
@pytest.mark.parametrize("bin_", range(8))
def test_target_follows_geometry(flip_x, flip_y, turns, bin_):
    angle = bin_ * math.pi / 4
    target = jnp.zeros(8).at[bin_].set(1.0)
    new_window = np.asarray(transform_window(jnp.asarray(blob_window(angle)), flip_x, flip_y, turns))
    new_target = np.asarray(transform_target(target, flip_x, flip_y, turns))
    assert int(np.argmax(new_target)) == int(direction_bins(blob_direction(new_window)))


def test_corridor_turns_with_its_target():
    window = np.ones((SIZE, SIZE, 1), np.float32)
    window[14:18, :] = 0  # an east-west corridor (rows are y)
    target = jnp.array([0.5, 0, 0, 0, 0.5, 0, 0, 0])
    turned = np.asarray(transform_window(jnp.asarray(window), False, False, 1))
    assert turned[:, 14:18].max() == 0 and turned[:, :14].min() == 1  # now north-south
    np.testing.assert_array_equal(transform_target(target, False, False, 1), [0, 0, 0.5, 0, 0, 0, 0.5, 0])
    # A flip of x swaps E/W, NE/NW, SE/SW.
    t = jnp.arange(8.0)
    np.testing.assert_array_equal(transform_target(t, True, False, 0), [4, 3, 2, 1, 0, 7, 6, 5])


def test_augment_batch(rng):
    windows = jnp.asarray(rng.random((6, 16, 16, 1)), jnp.float32)
    targets = jnp.asarray(rng.dirichlet(np.ones(8), 6), jnp.float32)
    fn = jax.jit(augment)
    w1, t1 = fn(jax.random.key(0), windows, targets)
    w2, t2 = fn(jax.random.key(0), windows, targets)
    w3, _ = fn(jax.random.key(5), windows, targets)
    assert w1.shape == windows.shape and t1.shape == targets.shape
    np.testing.assert_array_equal(w1, w2)
    np.testing.assert_array_equal(t1, t2)
    assert not np.array_equal(w1, w3)
    np.testing.assert_allclose(t1.sum(-1), 1.0, rtol=1e-6)
    for i in range(6):
        found = [
            (f, g, r)
            for f, g, r in TRANSFORMS
            if np.array_equal(transform_window(windows[i], f, g, r), w1[i])
            and np.array_equal(transform_target(targets[i], f, g, r), t1[i])
        ]
        assert found, f"sample {i} is no flip/rotation of its input"


def test_augment_rejects_bad_shapes():
    with pytest.raises(ValueError, match="square"):
        augment(jax.random.key(0), jnp.zeros((1, 8, 4, 1)), jnp.zeros((1, 8)))
    with pytest.raises(ValueError, match="divisible by 4"):
        augment(jax.random.key(0), jnp.zeros((1, 8, 8, 1)), jnp.zeros((1, 6)))


def test_augment_moves_each_target_with_its_geometry():
    bins = np.tile(np.arange(8), 16)  # 128 samples: every direction, each with its own random transform
    windows = jnp.asarray(np.stack([blob_window(b * math.pi / 4) for b in bins]))
    targets = jax.nn.one_hot(bins, 8)
    new_windows, new_targets = jax.jit(augment)(jax.random.key(3), windows, targets)
    moved = [int(direction_bins(blob_direction(np.asarray(w)))) for w in new_windows]
    np.testing.assert_array_equal(np.argmax(np.asarray(new_targets), -1), moved)
    assert all(len({m for m, b in zip(moved, bins) if b == j}) >= 4 for j in range(8))  # transforms vary
