"""Training pairs of several environments and the sampler that keeps big ones from dominating."""

import numpy as np
import pytest

from bff_jax import Grid, OccupancyMap
from bff_jax.prior import train
from bff_jax.prior.environments import Environment, balanced_weights, observation_weights, pair_set
from bff_jax.prior.windows import training_pairs, window_scale


def environment(name, rows, cols, seed, resolution=0.05):
    rng = np.random.default_rng(seed)
    occupied = rng.random((rows * 20, cols * 20)) < 0.2
    occupancy = OccupancyMap.from_occupied(occupied, origin=(float(seed), 0.0), resolution=resolution)
    grid = Grid((float(seed), 0.0), 1.0, (rows, cols))
    counts = rng.integers(0, 3, (rows, cols, 8)).astype(np.int32) * (rng.random((rows, cols, 1)) < 0.6)
    return Environment(name, occupancy, grid, counts)


def test_pair_set_stacks_each_environments_pairs_in_order():
    envs = [environment("a", 4, 5, 1), environment("b", 3, 3, 2), environment("c", 6, 2, 3, resolution=0.1)]
    got = pair_set(envs, 0.4, size=8)
    assert got.names == ("a", "b", "c")
    assert got.windows.shape == (len(got), 8, 8, 1) and got.windows.dtype == np.float32
    assert got.targets.shape == (len(got), 8) and got.group.dtype == np.int32
    start = 0
    for i, env in enumerate(envs):
        w, t, cells = training_pairs(
            env.occupancy, env.grid, env.counts, window_scale(0.4, env.occupancy.resolution), 8
        )
        sl = slice(start, start + len(t))
        np.testing.assert_array_equal(got.windows[sl], w)
        np.testing.assert_array_equal(got.targets[sl], t)
        assert np.all(got.group[sl] == i)
        np.testing.assert_array_equal(got.observations[sl], env.counts.sum(-1)[cells[:, 0], cells[:, 1]])
        start += len(t)
    assert start == len(got) and got.sizes() == {n: int((got.group == i).sum()) for i, n in enumerate(got.names)}


def test_pair_set_names_the_environment_that_fails():
    good, bad = environment("good", 3, 3, 1), environment("odd", 3, 3, 2, resolution=0.3)
    with pytest.raises(ValueError, match=r"environment 'odd'.*whole multiple"):
        pair_set([good, bad], 0.4, size=8)
    with pytest.raises(ValueError, match="names must differ"):
        pair_set([good, good], 0.4, size=8)
    with pytest.raises(ValueError, match="none given"):
        pair_set([], 0.4)


@pytest.mark.parametrize("power", [0.0, 0.5, 1.0])
def test_balanced_weights_match_a_loop(power):
    group = np.array([0] * 30 + [1] * 5 + [2] * 1 + [3] * 64)
    w = balanced_weights(group, power)
    sizes = {g: int((group == g).sum()) for g in set(group.tolist())}
    expected = np.array([sizes[g] ** -power for g in group])
    np.testing.assert_allclose(w, expected * group.size / expected.sum())
    share = {g: w[group == g].sum() for g in sizes}
    if power == 1.0:
        assert np.allclose(list(share.values()), group.size / 4)
    if power == 0.0:
        assert np.allclose(w, 1.0)


def test_balanced_weights_reject_bad_input():
    with pytest.raises(ValueError, match="group"):
        balanced_weights(np.array([0.5, 1.0]))
    with pytest.raises(ValueError, match="group"):
        balanced_weights(np.array([], np.int32))
    with pytest.raises(ValueError, match="power"):
        balanced_weights(np.array([0, 1]), 2.0)


def test_weighted_epochs_draw_in_proportion_and_replay():
    config = train.TrainConfig(seed=3)
    group = np.array([0] * 900 + [1] * 100)
    w = balanced_weights(group, 1.0)
    draws = np.concatenate([train.epoch_order(config, e, group.size, w) for e in range(20)])
    assert abs(np.mean(group[draws] == 1) - 0.5) < 0.03  # without weights it would be 0.1
    np.testing.assert_array_equal(
        train.epoch_order(config, 4, group.size, w), train.epoch_order(config, 4, group.size, w)
    )
    assert not np.array_equal(train.epoch_order(config, 4, group.size, w), train.epoch_order(config, 5, group.size, w))
    plain = train.epoch_order(config, 4, group.size)
    np.testing.assert_array_equal(np.sort(plain), np.arange(group.size))


@pytest.mark.parametrize("kind", ["none", "sqrt", "log"])
def test_observation_weights_keep_each_environments_share(kind):
    group = np.array([0, 0, 0, 1, 1])
    obs = np.array([1, 4, 16, 9, 0])
    w = observation_weights(obs, group, kind)
    f = {"none": np.ones(5), "sqrt": np.sqrt(obs), "log": np.log1p(obs)}[kind]
    for g in (0, 1):
        sel = group == g
        np.testing.assert_allclose(w[sel], f[sel] / f[sel].mean())
        assert w[sel].sum() == pytest.approx(sel.sum())
    with pytest.raises(ValueError, match="cell weight"):
        observation_weights(obs, group, "square")
    with pytest.raises(ValueError, match="observations"):
        observation_weights(obs[:3], group)
    for call, message in (
        (lambda: observation_weights(obs, group.astype(float), kind), "group: must be a non-empty 1-D array"),
        (lambda: observation_weights(obs, group - 1, kind), "group: must be a non-empty 1-D array"),
        (lambda: observation_weights(np.where(obs == 0, np.nan, obs), group, kind), "observations: must be finite"),
        (lambda: balanced_weights(group, "1"), "power: a number in"),
        (lambda: balanced_weights(group, None), "power: a number in"),
    ):
        with pytest.raises(ValueError, match=message):
            call()


def test_each_environment_fills_its_unknown_space_with_its_own_value_and_counts_come_back_whole():
    a = environment("a", 3, 3, 1)
    values = a.occupancy.values.copy()
    values[:] = -1  # all unknown
    dark = OccupancyMap(values, a.occupancy.grid)
    free = Environment("free", dark, a.grid, a.counts, unknown=0.0)
    walls = Environment("walls", dark, a.grid, a.counts, unknown=1.0)
    got = pair_set([free, walls], 0.4, size=8)
    # Outside the map is free: the unknown map itself is 0 in one and 1 in the other.
    assert np.all(got.windows[got.group == 0] == 0.0) and got.windows[got.group == 1].max() == 1.0
    forced = pair_set([free, walls], 0.4, size=8, unknown=1.0)
    np.testing.assert_array_equal(forced.windows[forced.group == 0], got.windows[got.group == 1])
    counts = got.counts()
    assert counts.dtype == np.float32 and counts.shape == got.targets.shape
    cells = np.argwhere(a.counts.sum(-1) >= 1)
    np.testing.assert_array_equal(counts[got.group == 0], a.counts[cells[:, 0], cells[:, 1]])
