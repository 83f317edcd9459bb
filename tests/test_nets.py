import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bff_jax.nets import FCDenseNet, NetConfig, abstract_variables, centre_output, init_variables, parameter_count, tiny_config

PAPER_PARAMETERS = 1_375_352


@pytest.mark.parametrize("upsampling", ["nearest", "transposed"])
def test_default_parameter_count(upsampling):
    assert parameter_count(NetConfig(upsampling=upsampling)) == PAPER_PARAMETERS


def test_default_output_shape_without_compiling():
    cfg = NetConfig()
    variables = abstract_variables(cfg)
    out = jax.eval_shape(lambda v, x: FCDenseNet(cfg).apply(v, x, train=False), variables, jnp.zeros((2, 64, 64, 1)))
    assert out.shape == (2, 64, 64, 8) and out.dtype == jnp.float32
    assert cfg.centre == 32


@pytest.fixture(scope="module")
def tiny():
    cfg = tiny_config()
    return cfg, init_variables(cfg, jax.random.key(0)), jax.jit(FCDenseNet(cfg).apply, static_argnames="train")


def test_tiny_forward(tiny, rng):
    cfg, variables, apply = tiny
    assert set(variables) == {"params", "batch_stats"}
    x = jnp.asarray(rng.random((3, 16, 16, 1)), jnp.float32)
    out = apply(variables, x, train=False)
    assert out.shape == (3, 16, 16, 8)
    np.testing.assert_allclose(out.sum(-1), 1.0, rtol=1e-5)
    centre = centre_output(out, cfg)
    assert centre.shape == (3, 8)
    np.testing.assert_array_equal(centre, out[:, 8, 8])


def test_eval_deterministic_train_random(tiny, rng):
    cfg, variables, apply = tiny
    x = jnp.asarray(rng.random((2, 16, 16, 1)), jnp.float32)
    a = apply(variables, x, train=False, rngs={"dropout": jax.random.key(1)})
    b = apply(variables, x, train=False, rngs={"dropout": jax.random.key(2)})
    np.testing.assert_array_equal(a, b)
    train = jax.jit(lambda key: FCDenseNet(cfg).apply(variables, x, train=True, rngs={"dropout": key}, mutable=["batch_stats"]))
    (c, c_stats), (d, _) = train(jax.random.key(1)), train(jax.random.key(2))
    assert not np.allclose(c, d)
    changed = jax.tree_util.tree_map(lambda u, v: not np.allclose(u, v), c_stats["batch_stats"], variables["batch_stats"])
    assert all(jax.tree_util.tree_leaves(changed))


def test_transposed_variant_shapes():
    cfg = tiny_config(upsampling="transposed")
    v = abstract_variables(cfg)
    out = jax.eval_shape(lambda v, x: FCDenseNet(cfg).apply(v, x, train=False), v, jnp.zeros((1, 16, 16, 1)))
    assert out.shape == (1, 16, 16, 8)
    assert parameter_count(cfg) == parameter_count(tiny_config())


def test_config_round_trip():
    cfg = tiny_config(k=4)
    assert NetConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown fields"):
        NetConfig.from_dict(cfg.to_dict() | {"depth": 3})


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"window": 18}, "multiple of 2"),
        ({"up_layers": (1,)}, "same non-zero length"),
        ({"growth": 0}, "positive"),
        ({"dropout": 1.0}, "dropout"),
        ({"upsampling": "bilinear"}, "upsampling"),
    ],
)
def test_bad_config(kwargs, message):
    with pytest.raises(ValueError, match=message):
        tiny_config(**kwargs)


def test_bad_input_shape(tiny):
    cfg, variables, _ = tiny
    with pytest.raises(ValueError, match=r"expected input \(B, 16, 16, 1\)"):
        FCDenseNet(cfg).apply(variables, jnp.zeros((1, 32, 32, 1)), train=False)
