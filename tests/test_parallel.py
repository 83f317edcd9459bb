import jax
import numpy as np
import pytest

from bff_jax import parallel, train
from bff_jax.nets import init_variables, tiny_config

NET = tiny_config()
CONFIG = train.TrainConfig(batch_size=8)


@pytest.fixture(scope="module")
def mesh():
    assert jax.device_count() == 2, "conftest asks for two CPU devices"
    return parallel.data_mesh()


def test_sharded_step_equals_single_device(mesh, rng):
    windows = (rng.random((8, 16, 16, 1)) < 0.3).astype(np.float32)
    targets = rng.dirichlet(np.ones(8), 8).astype(np.float32)
    single, m1 = jax.jit(train.make_train_step(NET, CONFIG))(train.create_state(NET, CONFIG), windows, targets)
    state = jax.device_put(train.create_state(NET, CONFIG), parallel.replicated(mesh))
    w = jax.device_put(windows, parallel.batch_sharding(mesh))
    t = jax.device_put(targets, parallel.batch_sharding(mesh))
    sharded, m2 = parallel.sharded_train_step(NET, CONFIG, mesh)(state, w, t)
    assert len(w.addressable_shards) == 2 and w.addressable_shards[0].data.shape == (4, 16, 16, 1)
    assert float(m2["loss"]) == pytest.approx(float(m1["loss"]), rel=1e-5)
    one, two = jax.device_get(single), jax.device_get(sharded)
    for a, b in zip(jax.tree_util.tree_leaves(one.batch_stats), jax.tree_util.tree_leaves(two.batch_stats)):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-7)  # global batch statistics
    # Adam's first step is lr * g / (|g| + eps): for gradients near eps it amplifies reduction-order
    # rounding, so parameters agree to a tenth of one step (lr = 1e-3), not to float epsilon.
    for a, b in zip(jax.tree_util.tree_leaves(one.params), jax.tree_util.tree_leaves(two.params)):
        np.testing.assert_allclose(a, b, atol=1e-4)


def test_sharded_predict_equals_single_device(mesh, rng):
    variables = init_variables(NET, jax.random.key(0))
    windows = rng.random((6, 16, 16, 1)).astype(np.float32)
    one = jax.jit(train.make_predict(NET))(variables, windows)
    two = parallel.sharded_predict(NET, mesh)(jax.device_put(variables, parallel.replicated(mesh)),
                                             jax.device_put(windows, parallel.batch_sharding(mesh)))
    np.testing.assert_allclose(two, one, rtol=1e-5, atol=1e-6)


def test_batch_must_divide(mesh):
    with pytest.raises(ValueError, match="not divisible by the 2 devices"):
        parallel.check_divisible(7, mesh)
