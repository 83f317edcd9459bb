"""Multi-scale input: windows of one cell at several resolutions as channels of one network."""

import jax
import numpy as np
import pytest

from bff_jax import Grid, OccupancyMap
from bff_jax.prior import train
from bff_jax.prior.environments import Environment, pair_set
from bff_jax.prior.inference import make_predict
from bff_jax.prior.nets import FCDenseNet, NetConfig, init_variables, parameter_count, tiny_config
from bff_jax.prior.prior_maps import prior_map
from bff_jax.prior.windows import training_pairs, window_scales, windows_at

NET = tiny_config(scales=(1, 2, 4))


@pytest.fixture(scope="module")
def occupancy():
    rng = np.random.default_rng(0)
    return OccupancyMap.from_occupied(rng.random((120, 100)) < 0.25, origin=(-1.0, 2.0), resolution=0.05)


def test_multi_scale_windows_are_the_single_scale_crops_at_each_scale(occupancy):
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-1, 4, 9), rng.uniform(2, 8, 9)
    scales = window_scales(0.2, 0.05, (1, 2, 4))
    assert scales == (4, 8, 16) and window_scales(0.2, 0.05) == 4
    stacked = windows_at(occupancy, x, y, scales, size=16)
    assert stacked.shape == (9, 16, 16, 3) and stacked.dtype == np.float32
    for j, s in enumerate(scales):
        np.testing.assert_array_equal(stacked[..., j : j + 1], windows_at(occupancy, x, y, s, size=16))
    grid = Grid((-1.0, 2.0), 1.0, (6, 5))
    counts = rng.integers(0, 3, (6, 5, 8)).astype(np.int32)
    w, t, _ = training_pairs(occupancy, grid, counts, scales, 16)
    w1, t1, _ = training_pairs(occupancy, grid, counts, 8, 16)
    np.testing.assert_array_equal(w[..., 1:2], w1)
    np.testing.assert_array_equal(t, t1)
    ps = pair_set([Environment("a", occupancy, grid, counts)], 0.2, 16, scales=(1, 2, 4))
    np.testing.assert_array_equal(ps.windows, w)


def test_net_config_scales():
    assert NetConfig().scales == (1,) and NetConfig().channels == 1
    assert NET.channels == 3 and NET.to_dict()["scales"] == [1, 2, 4]
    assert NetConfig.from_dict(NET.to_dict()) == NET
    old = {k: v for k, v in tiny_config().to_dict().items() if k != "scales"}  # a checkpoint of before
    assert NetConfig.from_dict(old).scales == (1,)
    for bad in ((), (0, 1), (1, 1), ("a",), "12"):
        with pytest.raises(ValueError, match="scales"):
            tiny_config(scales=bad)
    # only the first convolution sees the channels: 3 x 3 x (3 - 1) x filters more weights
    assert parameter_count(NET) - parameter_count(tiny_config()) == 9 * 2 * NET.first_filters


def test_multi_scale_network_trains_and_maps(occupancy, tmp_path):
    variables = init_variables(NET, jax.random.key(0))
    with pytest.raises(ValueError, match=r"expected input \(B, 16, 16, 3\)"):
        FCDenseNet(NET).apply(variables, np.zeros((1, 16, 16, 1), np.float32), train=False)
    rng = np.random.default_rng(2)
    windows = (rng.random((24, 16, 16, 3)) < 0.3).astype(np.float32)
    targets = rng.dirichlet(np.ones(8), 24).astype(np.float32)
    config = train.TrainConfig(epochs=1, batch_size=8, eval_batch=8)
    result = train.fit(NET, config, (windows, targets), None, tmp_path, progress=False)
    assert np.isfinite(result.history[0]["val_loss"])
    with pytest.raises(ValueError, match=r"\(n, 16, 16, 3\)"):
        train.fit(NET, config, (windows[..., :1], targets), None, tmp_path / "bad", progress=False)
    grid = Grid((-1.0, 2.0), 1.0, (6, 5))
    pm = prior_map(result.state.variables, NET, occupancy, grid, 0.2)
    assert pm.prior.shape == (6, 5, 8) and pm.source["input_resolutions"] == [0.2, 0.4, 0.8]
    cx, cy = grid.cell_centres()
    w = windows_at(occupancy, cx.ravel(), cy.ravel(), (4, 8, 16), 16)
    expected = np.asarray(make_predict(NET)(result.state.variables, w))
    np.testing.assert_allclose(pm.prior.reshape(-1, 8), expected / expected.sum(-1, keepdims=True), atol=1e-6)
