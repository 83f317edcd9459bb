"""Map-side inputs (unknown space, distance to walls) and the concentration head (a learned alpha map)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bff_jax import Grid, OccupancyMap
from bff_jax.alpha import dirichlet_multinomial_log_marginals
from bff_jax.defaults import DEFAULT_ALPHA
from bff_jax.prior import train
from bff_jax.prior.checkpoints import check_net
from bff_jax.prior.environments import Environment, pair_set
from bff_jax.prior.nets import (
    CONCENTRATION_SCALE,
    FCDenseNet,
    NetConfig,
    abstract_variables,
    init_variables,
    split_output,
    tiny_config,
    widen,
)
from bff_jax.prior.prior_maps import PriorMap, prior_map
from bff_jax.prior.windows import WALL_RANGE, map_layers, windows_at

INPUTS = tiny_config(inputs=("occupancy", "unknown", "walls"))
HEAD = tiny_config(concentration_head=True)


@pytest.fixture(scope="module")
def occupancy():
    rng = np.random.default_rng(0)
    values = np.where(rng.random((40, 30)) < 0.1, 100, 0)
    values[:, :5] = -1  # unknown strip on the left
    return OccupancyMap(values.astype(np.int8), Grid((-1.0, 2.0), 0.1, (40, 30)))


def test_map_layers_match_a_loop(occupancy):
    occ, unknown, walls = (v for v, _ in map_layers(occupancy, 1.0, ("occupancy", "unknown", "walls")))
    assert occ.dtype == unknown.dtype == walls.dtype == np.float32
    np.testing.assert_array_equal(unknown, occupancy.unknown.astype(np.float32))
    blocked = np.argwhere(occupancy.occupied)  # unknown space is not a wall, though occupied in `occ`
    assert (occ[occupancy.unknown] == 1).all() and walls[occupancy.unknown].max() > 0
    rng = np.random.default_rng(1)
    for r, c in rng.integers(0, (40, 30), (25, 2)):
        d = np.sqrt(((blocked - (r, c)) ** 2).sum(1)).min() * occupancy.resolution
        assert walls[r, c] == pytest.approx(min(d, WALL_RANGE) / WALL_RANGE, abs=1e-6)
    free = OccupancyMap.from_occupied(np.zeros((5, 5), bool))
    np.testing.assert_array_equal(map_layers(free, 1.0, ("walls",))[0][0], np.ones((5, 5), np.float32))
    for bad in ((), ("occupancy", "doors")):
        with pytest.raises(ValueError, match="inputs: map layers among"):
            map_layers(occupancy, 1.0, bad)
    with pytest.raises(ValueError, match="inputs: a sequence of map layer names, got the string 'walls'"):
        windows_at(occupancy, [0.0], [3.0], 1, size=8, inputs="walls")


def test_windows_stack_one_channel_per_layer_and_scale(occupancy):
    rng = np.random.default_rng(2)
    x, y = rng.uniform(-1, 2, 7), rng.uniform(2, 6, 7)
    layers = ("occupancy", "unknown", "walls")
    w = windows_at(occupancy, x, y, (1, 2), size=8, inputs=layers)
    assert w.shape == (7, 8, 8, 6) and w.dtype == np.float32
    for j, s in enumerate((1, 2)):
        np.testing.assert_array_equal(w[..., 3 * j : 3 * j + 1], windows_at(occupancy, x, y, s, size=8))
        np.testing.assert_array_equal(w[..., 3 * j : 3 * j + 3], windows_at(occupancy, x, y, s, size=8, inputs=layers))
    # Far outside the map: free, no unknown space, far from walls.
    outside = windows_at(occupancy, [100.0], [100.0], 1, size=8, inputs=layers)
    np.testing.assert_array_equal(outside[0], np.broadcast_to([0.0, 0.0, 1.0], (8, 8, 3)))
    grid = Grid((-1.0, 2.0), 1.0, (4, 3))
    counts = rng.integers(0, 3, (4, 3, 8)).astype(np.int32)
    ps = pair_set([Environment("a", occupancy, grid, counts)], 0.1, 8, inputs=layers)
    assert ps.windows.shape[1:] == (8, 8, 3)
    np.testing.assert_array_equal(
        ps.windows[..., :1], pair_set([Environment("a", occupancy, grid, counts)], 0.1, 8).windows
    )


def test_net_config_inputs_and_head():
    assert NetConfig().inputs == ("occupancy",) and not NetConfig().concentration_head
    assert INPUTS.channels == 3 and tiny_config(inputs=("occupancy", "walls"), scales=(1, 2)).channels == 4
    assert HEAD.outputs == 9 and tiny_config().outputs == 8
    for config in (INPUTS, HEAD):
        assert NetConfig.from_dict(config.to_dict()) == config
    old = {k: v for k, v in tiny_config().to_dict().items() if k not in ("inputs", "concentration_head")}
    assert NetConfig.from_dict(old) == tiny_config()
    for bad in ((), ("unknown",), ("occupancy", "occupancy"), ("occupancy", "doors"), "occupancy", (1,)):
        with pytest.raises(ValueError, match="inputs"):
            tiny_config(inputs=bad)
    with pytest.raises(ValueError, match="concentration_head"):
        tiny_config(concentration_head=1)
    with pytest.raises(ValueError, match=r"differing fields .*: concentration_head=True vs False"):
        check_net({"net": HEAD.to_dict()}, tiny_config(), "ckpt")
    with pytest.raises(ValueError, match=r"differing fields .*: inputs=\['occupancy'\] vs \['occupancy', 'unknown'"):
        check_net({"net": tiny_config().to_dict()}, INPUTS, "ckpt")


def test_head_outputs_probabilities_and_a_positive_concentration():
    shape = jax.eval_shape(
        lambda v, x: FCDenseNet(HEAD).apply(v, x, train=False), abstract_variables(HEAD), jnp.zeros((2, 16, 16, 1))
    )
    assert shape.shape == (2, 16, 16, 9) and shape.dtype == jnp.float32
    variables = init_variables(HEAD, jax.random.key(0))
    x = (np.random.default_rng(3).random((3, 16, 16, 1)) < 0.3).astype(np.float32)
    out = FCDenseNet(HEAD).apply(variables, x, train=False, centre_only=True)
    probs, alpha = split_output(out, HEAD)
    assert probs.shape == (3, 8) and alpha.shape == (3,)
    np.testing.assert_allclose(np.asarray(probs).sum(-1), 1.0, atol=1e-5)
    assert np.all(np.asarray(alpha) > 0)
    plain = tiny_config()
    assert split_output(out[:, :8], plain)[1] is None


def test_per_window_concentration_in_the_dm_loss_matches_a_loop():
    rng = np.random.default_rng(4)
    probs = rng.dirichlet(np.ones(8), 6).astype(np.float32)
    counts = rng.integers(0, 5, (6, 8)).astype(np.float32)
    alpha = rng.uniform(0.5, 20, 6).astype(np.float32)
    expected = np.mean(
        [
            -float(dirichlet_multinomial_log_marginals(probs[i], counts[i], float(alpha[i]))) / max(counts[i].sum(), 1)
            for i in range(6)
        ]
    )
    assert float(train.centre_loss(probs, counts, "dm", alpha)) == pytest.approx(expected, rel=1e-5)
    preds = np.concatenate([probs, alpha[:, None]], -1)
    assert train.validation_loss(preds, counts, "dm", 5.0) == pytest.approx(expected, rel=1e-5)


@pytest.fixture(scope="module")
def trained_head(tmp_path_factory):
    rng = np.random.default_rng(5)
    windows = (rng.random((24, 16, 16, 1)) < 0.3).astype(np.float32)
    counts = rng.integers(0, 4, (24, 8)).astype(np.float32)
    config = train.TrainConfig(epochs=1, batch_size=8, eval_batch=8, loss="dm")
    return train.fit(HEAD, config, (windows, counts), None, tmp_path_factory.mktemp("head"), progress=False)


def test_head_trains_with_the_dm_loss_only(trained_head, tmp_path):
    assert np.isfinite(trained_head.history[0]["val_loss"])
    windows = np.zeros((8, 16, 16, 1), np.float32)
    targets = np.full((8, 8), 1 / 8, np.float32)
    with pytest.raises(ValueError, match="concentration head learns it from the dm loss only"):
        train.fit(HEAD, train.TrainConfig(epochs=1, batch_size=8), (windows, targets), None, tmp_path, progress=False)


def test_head_prior_map_has_a_concentration_map(trained_head, tmp_path):
    occupied = np.random.default_rng(6).random((60, 50)) < 0.2
    occupied[:20, :20] = True  # a solid block: its cells have no free pixel
    occ = OccupancyMap.from_occupied(occupied, resolution=0.1)
    grid = Grid((0.0, 0.0), 1.0, (6, 5))
    pm = prior_map(trained_head.state.variables, HEAD, occ, grid, 0.1, cells="free")
    assert pm.prior.shape == (6, 5, 8) and pm.concentration.shape == (6, 5)
    assert pm.concentration.dtype == np.float32 and np.all(pm.concentration > 0)
    assert "concentration head" in pm.source["concentration"]
    assert not pm.computed.all() and np.all(pm.concentration[~pm.computed] == DEFAULT_ALPHA)
    assert np.any(pm.concentration[pm.computed] != DEFAULT_ALPHA)
    path = pm.save(tmp_path / "head.npz")
    np.testing.assert_array_equal(PriorMap.load(path).concentration, pm.concentration)
    assert PriorMap.load(pm.save(tmp_path / "fixed.npz", alpha=3.0)).concentration is None
    plain = tiny_config()
    assert prior_map(init_variables(plain, jax.random.key(0)), plain, occ, grid, 0.1).concentration is None
    assert CONCENTRATION_SCALE == DEFAULT_ALPHA


def test_widen_keeps_the_priors_and_starts_the_head_at_the_default_alpha():
    narrow = tiny_config(scales=(1, 2))
    wide = tiny_config(scales=(1, 2), inputs=("occupancy", "walls"), concentration_head=True)
    variables = init_variables(narrow, jax.random.key(1))
    widened = widen(variables, narrow, wide)
    x = (np.random.default_rng(7).random((3, 16, 16, 2)) < 0.3).astype(np.float32)
    extra = np.random.default_rng(8).random((3, 16, 16, 2)).astype(np.float32)
    x_wide = np.stack([x[..., 0], extra[..., 0], x[..., 1], extra[..., 1]], axis=-1)
    before = FCDenseNet(narrow).apply(variables, x, train=False, centre_only=True)
    probs, alpha = split_output(FCDenseNet(wide).apply(widened, x_wide, train=False, centre_only=True), wide)
    np.testing.assert_allclose(np.asarray(probs), np.asarray(before), atol=1e-6)
    np.testing.assert_allclose(np.asarray(alpha), CONCENTRATION_SCALE, rtol=1e-6)
    assert jax.tree.structure(widened) == jax.tree.structure(abstract_variables(wide))
    middle = tiny_config(inputs=("occupancy", "unknown", "walls"))
    from_walls = widen(
        init_variables(tiny_config(inputs=("occupancy", "walls")), jax.random.key(2)),
        tiny_config(inputs=("occupancy", "walls")),
        middle,
    )
    kernel = next(v for v in jax.tree.leaves(from_walls["params"]) if v.ndim == 4 and v.shape[2] == 3)
    assert np.all(np.asarray(kernel)[:, :, 1] == 0) and np.any(np.asarray(kernel)[:, :, 2] != 0)
    for bad in (tiny_config(growth=5), tiny_config(scales=(1, 2), inputs=("occupancy", "unknown"))):
        with pytest.raises(ValueError, match="widen: "):
            widen(
                init_variables(tiny_config(scales=(1, 2), inputs=("occupancy", "walls")), jax.random.key(0)),
                tiny_config(scales=(1, 2), inputs=("occupancy", "walls")),
                bad,
            )
