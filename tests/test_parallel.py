import jax
import numpy as np
import pytest
from helpers import assert_trees_close

from bff_jax import Grid, likelihood_curves, parallel, testing
from bff_jax.prior import inference, prior_maps, train
from bff_jax.prior.nets import init_variables, tiny_config

NET = tiny_config()
CONFIG = train.TrainConfig(batch_size=8, epochs=2, eval_batch=8)


@pytest.fixture(scope="module")
def mesh():
    assert jax.device_count() == 2, "conftest asks for two CPU devices"
    return parallel.data_mesh()


def assert_states_close(one, two, stats_rtol=1e-5, stats_atol=1e-6):
    one, two = jax.device_get(one), jax.device_get(two)
    assert_trees_close(one.batch_stats, two.batch_stats, rtol=stats_rtol, atol=stats_atol, what="batch statistics")
    # Adam's first step is lr * g / (|g| + eps): for gradients near eps it amplifies reduction-order
    # rounding, so parameters agree to a tenth of one step (lr = 1e-3) per step, not to float epsilon.
    assert_trees_close(one.params, two.params, atol=1e-4 * max(int(one.step), 1), what="params")


def test_sharded_step_equals_single_device(mesh, rng):
    windows = (rng.random((8, 16, 16, 1)) < 0.3).astype(np.float32)
    targets = rng.dirichlet(np.ones(8), 8).astype(np.float32)
    single, m1 = jax.jit(train.make_train_step(NET, CONFIG))(train.create_state(NET, CONFIG), windows, targets)
    state = jax.device_put(train.create_state(NET, CONFIG), parallel.replicated(mesh))
    w = jax.device_put(windows, parallel.batch_sharding(mesh))
    t = jax.device_put(targets, parallel.batch_sharding(mesh))
    sharded, m2 = train.jitted_train_step(NET, CONFIG, mesh)(state, w, t)
    assert len(w.addressable_shards) == 2 and w.addressable_shards[0].data.shape == (4, 16, 16, 1)
    assert float(m2["loss"]) == pytest.approx(float(m1["loss"]), rel=1e-5)
    assert_states_close(single, sharded)


@pytest.mark.slow
def test_fit_over_a_mesh_equals_one_device(mesh, rng, tmp_path):
    windows = (rng.random((24, 16, 16, 1)) < 0.3).astype(np.float32)
    targets = rng.dirichlet(np.ones(8), 24).astype(np.float32)
    one = train.fit(NET, CONFIG, (windows, targets), None, tmp_path / "one", progress=False)
    two = train.fit(NET, CONFIG, (windows, targets), None, tmp_path / "two", progress=False, mesh=mesh)
    assert two.state.params["Conv_0"]["kernel"].sharding.is_fully_replicated
    for a, b in zip(one.history, two.history, strict=True):
        assert a["step"] == b["step"] and a["epoch"] == b["epoch"]
        assert b["train_loss"] == pytest.approx(a["train_loss"], rel=1e-4)
        assert b["val_loss"] == pytest.approx(a["val_loss"], rel=1e-3)
    # After several steps the parameters' differences (above) feed the later steps' statistics: a mean
    # near zero (-0.01196 against -0.01193 with the narrow kernels) needs an absolute tolerance too.
    assert_states_close(one.state, two.state, stats_rtol=1e-3, stats_atol=1e-4)


@pytest.mark.slow
def test_fit_batch_must_divide_over_the_mesh(mesh, rng, tmp_path):
    windows = np.zeros((8, 16, 16, 1), np.float32)
    targets = np.full((8, 8), 1 / 8, np.float32)
    with pytest.raises(ValueError, match="eval_batch 7 is not divisible by the 2 devices"):
        train.fit(
            NET,
            train.TrainConfig(batch_size=8, eval_batch=7),
            (windows, targets),
            None,
            tmp_path,
            mesh=mesh,
            progress=False,
        )


def test_sharded_predict_equals_single_device(mesh, rng):
    variables = init_variables(NET, jax.random.key(0))
    windows = rng.random((6, 16, 16, 1)).astype(np.float32)
    one = jax.jit(inference.make_predict(NET))(variables, windows)
    two = inference.jitted_predict(NET, mesh)(
        jax.device_put(variables, parallel.replicated(mesh)), jax.device_put(windows, parallel.batch_sharding(mesh))
    )
    np.testing.assert_allclose(two, one, rtol=1e-5, atol=1e-6)


def test_prior_map_over_a_mesh(mesh):
    variables = init_variables(NET, jax.random.key(0))
    occupancy = testing.t_junction_map()
    grid = Grid(occupancy.origin, 1.0, (6, 7))
    one = prior_maps.prior_map(variables, NET, occupancy, grid, 0.4, batch=8)
    two = prior_maps.prior_map(variables, NET, occupancy, grid, 0.4, batch=8, mesh=mesh)
    np.testing.assert_allclose(two.prior, one.prior, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="batch 5 is not divisible"):
        prior_maps.prior_map(variables, NET, occupancy, grid, 0.4, batch=5, mesh=mesh)
    assert prior_maps.default_batch(mesh) == 4 * mesh.devices.size
    three = prior_maps.prior_map(variables, NET, occupancy, grid, 0.4, mesh=mesh)
    np.testing.assert_allclose(three.prior, one.prior, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("alpha", [3.0, "fit"])
def test_sharded_curves_equal_likelihood_curves(mesh, rng, alpha):
    grid = Grid((0.0, 0.0), 1.0, (5, 6))

    def points(n):  # some off the grid
        return rng.uniform(-1, 7, n), rng.uniform(-1, 6, n), rng.uniform(-np.pi, np.pi, n)

    fit, evaluation = points(1001), points(777)
    sizes = np.arange(0, 1001, 100)  # 11: not a multiple of the 2 devices
    priors = {"p": rng.dirichlet(np.ones(8), (5, 6))}
    want = likelihood_curves(grid, fit, evaluation, sizes, priors, alpha=alpha)
    got = parallel.sharded_likelihood_curves(mesh, grid, fit, evaluation, sizes, priors, alpha=alpha)
    np.testing.assert_array_equal(got.n, want.n)
    assert (got.n_eval, got.n_eval_outside, got.n_fit, got.n_fit_outside) == (
        want.n_eval,
        want.n_eval_outside,
        want.n_fit,
        want.n_fit_outside,
    )
    assert got.upper_bound == pytest.approx(want.upper_bound, rel=1e-6)
    assert set(got.values) == set(want.values)
    for name in want.values:
        np.testing.assert_allclose(got.values[name], want.values[name], rtol=1e-5)
        # Sharded counts sum in another order; near a flat optimum the fitted alpha moves by float32 noise.
        np.testing.assert_allclose(got.alphas.get(name, 0), want.alphas.get(name, 0), rtol=2e-3)


def test_sharded_curves_reject_sizes_past_the_data(mesh):
    grid = Grid((0.0, 0.0), 1.0, (2, 2))
    pts = (np.zeros(3), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="exceeds the 3 fit observations"):
        parallel.sharded_likelihood_curves(mesh, grid, pts, pts, [0, 4])
    with pytest.raises(ValueError, match="sizes"):
        parallel.sharded_likelihood_curves(mesh, grid, pts, pts, [])


def test_batch_must_divide(mesh):
    with pytest.raises(ValueError, match="not divisible by the 2 devices"):
        parallel.check_divisible(7, mesh)
