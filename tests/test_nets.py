import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bff_jax.prior import nets
from bff_jax.prior.nets import (
    FCDenseNet,
    NetConfig,
    abstract_variables,
    centre_output,
    init_variables,
    max_pool_2x2,
    parameter_count,
    tiny_config,
    up_path_crops,
)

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
    train = jax.jit(
        lambda key: FCDenseNet(cfg).apply(variables, x, train=True, rngs={"dropout": key}, mutable=["batch_stats"])
    )
    (c, c_stats), (d, _) = train(jax.random.key(1)), train(jax.random.key(2))
    assert not np.allclose(c, d)
    changed = jax.tree_util.tree_map(
        lambda u, v: not np.allclose(u, v), c_stats["batch_stats"], variables["batch_stats"]
    )
    assert all(jax.tree_util.tree_leaves(changed))


def test_transposed_variant_shapes():
    cfg = tiny_config(upsampling="transposed")
    v = abstract_variables(cfg)
    out = jax.eval_shape(lambda v, x: FCDenseNet(cfg).apply(v, x, train=False), v, jnp.zeros((1, 16, 16, 1)))
    assert out.shape == (1, 16, 16, 8)
    assert parameter_count(cfg) == parameter_count(tiny_config())


def test_config_round_trip():
    cfg = tiny_config(k=4, conv="xla")
    assert NetConfig.from_dict(cfg.to_dict()) == cfg
    assert "conv" not in cfg.architecture() and cfg.architecture() == tiny_config(k=4).architecture()
    # Configurations saved before the conv setting existed read as "auto".
    assert NetConfig.from_dict({k: v for k, v in cfg.to_dict().items() if k != "conv"}).conv == "auto"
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
        ({"growth": 2.5}, "growth must be an integer"),
        ({"down_layers": "44"}, "down_layers must be a list or tuple"),
        ({"down_layers": (4, "4")}, "down_layers must be integers"),
        ({"k": True}, "k must be an integer"),
        ({"conv": "gpu"}, "conv must be one of"),
    ],
)
def test_bad_config(kwargs, message):
    with pytest.raises(ValueError, match=message):
        tiny_config(**kwargs)


def test_bad_input_shape(tiny):
    cfg, variables, _ = tiny
    with pytest.raises(ValueError, match=r"expected input \(B, 16, 16, 1\)"):
        FCDenseNet(cfg).apply(variables, jnp.zeros((1, 32, 32, 1)), train=False)


def with_random_batch_stats(variables, key):
    """Inference-mode batch norm that is not the identity: means ~ N(0, 0.2), variances in [0.5, 1.5]."""
    flat, tree = jax.tree_util.tree_flatten_with_path(variables["batch_stats"])
    keys = jax.random.split(key, len(flat))
    stats = [
        0.5 + jax.random.uniform(k, a.shape) if "var" in str(path[-1]) else 0.2 * jax.random.normal(k, a.shape)
        for (path, a), k in zip(flat, keys, strict=True)
    ]
    return {"params": variables["params"], "batch_stats": jax.tree_util.tree_unflatten(tree, stats)}


CENTRE_CONFIGS = {
    "tiny": tiny_config(),
    "tiny-transposed": tiny_config(upsampling="transposed"),
    "three-levels": tiny_config(window=32, down_layers=(2, 1, 1), up_layers=(1, 1, 2)),
}


def full_and_centre(cfg, rng):
    variables = with_random_batch_stats(init_variables(cfg, jax.random.key(0)), jax.random.key(1))
    x = jnp.asarray(rng.random((3, cfg.window, cfg.window, 1)) < 0.4, jnp.float32)
    model = FCDenseNet(cfg)
    full = jax.jit(lambda v, x: centre_output(model.apply(v, x, train=False), cfg))(variables, x)
    centre = jax.jit(lambda v, x: model.apply(v, x, train=False, centre_only=True))(variables, x)
    return full, centre


@pytest.mark.parametrize("name", sorted(CENTRE_CONFIGS))
def test_centre_only_equals_full_network_in_inference(name, rng):
    full, centre = full_and_centre(CENTRE_CONFIGS[name], rng)
    assert centre.shape == (3, 8) and centre.dtype == jnp.float32
    assert float(jnp.std(full, axis=0).max()) > 1e-3  # the windows give different priors
    np.testing.assert_allclose(centre, full, rtol=1e-5, atol=1e-6)


def test_centre_only_needs_its_whole_crop(rng, monkeypatch):
    """One pixel less of context at full resolution changes the result: the crop is not oversized."""
    cfg = CENTRE_CONFIGS["tiny"]
    exact = up_path_crops(cfg)
    shrunk = [*exact[:-1], (exact[-1][0], (exact[-1][1][0] + 1, exact[-1][1][1] - 1))]
    monkeypatch.setattr(nets, "up_path_crops", lambda _: shrunk)
    full, centre = full_and_centre(cfg, rng)
    assert not np.allclose(centre, full, rtol=1e-5, atol=1e-6)


def test_up_path_crops_of_the_default_network():
    crops = up_path_crops(NetConfig())
    assert len(crops) == 5
    # Full resolution: the centre (32) plus 4 pixels for the block's 4 layers; 32 x 32: 13..19 plus 4.
    assert crops[-1] == ((13, 19), (28, 36))
    assert crops[-2] == ((3, 12), (9, 23))
    assert crops[0] == ((0, 1), (0, 3))  # coarse levels are needed whole


def test_centre_only_default_network_shape_without_compiling():
    cfg = NetConfig()
    out = jax.eval_shape(
        lambda v, x: FCDenseNet(cfg).apply(v, x, train=False, centre_only=True),
        abstract_variables(cfg),
        jnp.zeros((2, 64, 64, 1)),
    )
    assert out.shape == (2, 8) and out.dtype == jnp.float32


def test_centre_only_training_uses_cropped_statistics(tiny, rng):
    cfg, variables, _ = tiny
    x = jnp.asarray(rng.random((4, 16, 16, 1)) < 0.4, jnp.float32)

    def run(centre_only):
        return FCDenseNet(cfg).apply(
            variables,
            x,
            train=True,
            centre_only=centre_only,
            rngs={"dropout": jax.random.key(3)},
            mutable=["batch_stats"],
        )

    (_, full_stats), (centre, centre_stats) = jax.jit(lambda: run(False))(), jax.jit(lambda: run(True))()
    assert centre.shape == (4, 8)
    assert jax.tree_util.tree_structure(full_stats) == jax.tree_util.tree_structure(centre_stats)
    # The last up block sees a crop, so its statistics differ; the down path sees whole windows in both.
    last_up = f"DenseBlock_{len(cfg.down_layers) * 2}"
    assert not np.allclose(
        full_stats["batch_stats"][last_up]["DenseLayer_0"]["BatchNorm_0"]["mean"],
        centre_stats["batch_stats"][last_up]["DenseLayer_0"]["BatchNorm_0"]["mean"],
    )
    np.testing.assert_allclose(
        full_stats["batch_stats"]["DenseBlock_0"]["DenseLayer_0"]["BatchNorm_0"]["mean"],
        centre_stats["batch_stats"]["DenseBlock_0"]["DenseLayer_0"]["BatchNorm_0"]["mean"],
        rtol=1e-6,
    )


def test_max_pool_2x2_matches_flax(rng):
    x = jnp.asarray(rng.normal(size=(2, 6, 4, 3)), jnp.float32)
    out = max_pool_2x2(x)
    assert out.shape == (2, 3, 2, 3)
    np.testing.assert_array_equal(out, nn.max_pool(x, (2, 2), strides=(2, 2)))


def test_the_model_registry_builds_and_names_the_fc_densenet_and_refuses_strangers():
    from bff_jax.errors import ConfigError
    from bff_jax.prior import models

    net = tiny_config()
    assert models.names() == ["fc-densenet"] and models.name_of(net) == "fc-densenet"
    assert isinstance(models.build(net), FCDenseNet)
    assert models.from_dict(net.to_dict()) == net
    variables = models.init_variables(net, jax.random.key(0))
    assert jax.tree_util.tree_structure(variables) == jax.tree_util.tree_structure(
        init_variables(net, jax.random.key(0))
    )
    with pytest.raises(ConfigError, match="not a registered architecture"):
        models.from_dict(net.to_dict(), "transformer")
    with pytest.raises(ConfigError, match="not the configuration of a registered model"):
        models.name_of(object())
    with pytest.raises(ConfigError, match="already registered"):
        models.register("fc-densenet", NetConfig, FCDenseNet)
