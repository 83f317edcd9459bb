import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import assert_trees_close
from jax import lax

from bff_jax.prior.conv import conv_general_dilated_for, conv_same, flax_conv_same
from bff_jax.prior.nets import FCDenseNet, init_variables, tiny_config


def reference(x, w):
    return lax.conv_general_dilated(x, w, (1, 1), "SAME", dimension_numbers=("NHWC", "HWIO", "NHWC"))


@pytest.mark.parametrize("kernel", [(3, 3), (1, 1), (5, 3)])
def test_values_and_gradients_match_lax(kernel, rng):
    x = jnp.asarray(rng.normal(size=(2, 7, 6, 5)), jnp.float32)
    w = jnp.asarray(rng.normal(size=(*kernel, 5, 3)), jnp.float32)
    dy = jnp.asarray(rng.normal(size=(2, 7, 6, 3)), jnp.float32)
    out, vjp = jax.vjp(conv_same, x, w)
    ref, ref_vjp = jax.vjp(reference, x, w)
    assert out.shape == (2, 7, 6, 3) and out.dtype == jnp.float32
    np.testing.assert_allclose(out, ref, rtol=1e-5, atol=1e-5)
    for got, want in zip(vjp(dy), ref_vjp(dy), strict=True):
        assert got.shape == want.shape and got.dtype == want.dtype
        np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)


def test_kernel_gradient_against_loop(rng):
    """dw[i, j, c, o] = sum over pixels of x_padded[h + i, w + j, c] * dy[h, w, o]."""
    x = rng.normal(size=(1, 4, 5, 2))
    dy = rng.normal(size=(1, 4, 5, 3))
    _, vjp = jax.vjp(conv_same, jnp.asarray(x, jnp.float32), jnp.zeros((3, 3, 2, 3), jnp.float32))
    dw = np.asarray(vjp(jnp.asarray(dy, jnp.float32))[1])
    xp = np.pad(x, ((0, 0), (1, 1), (1, 1), (0, 0)))
    want = np.zeros((3, 3, 2, 3))
    for i in range(3):
        for j in range(3):
            for h in range(4):
                for v in range(5):
                    want[i, j] += np.outer(xp[0, h + i, v + j], dy[0, h, v])
    np.testing.assert_allclose(dw, want, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"window_strides": (2, 2)}, "window_strides"),
        ({"padding": "VALID"}, "padding"),
        ({"rhs_dilation": (2, 2)}, "rhs_dilation"),
        ({"feature_group_count": 2}, "feature_group_count"),
        ({"precision": lax.Precision.HIGHEST}, "precision"),
    ],
)
def test_flax_wrapper_rejects_what_it_does_not_compute(kwargs, message):
    args = {"window_strides": (1, 1), "padding": "SAME"} | kwargs
    x, w = jnp.zeros((1, 4, 4, 2)), jnp.zeros((3, 3, 2, 2))
    with pytest.raises(ValueError, match=message):
        flax_conv_same(x, w, args.pop("window_strides"), args.pop("padding"), **args)


def test_even_kernel_rejected():
    with pytest.raises(ValueError, match="odd kernel"):
        flax_conv_same(jnp.zeros((1, 4, 4, 2)), jnp.zeros((2, 2, 2, 2)), (1, 1), "SAME")


def test_kernel_gradient_choices_give_the_same_gradients(rng):
    """The runtime choice changes the weight gradient's kernel, not its value (on CPU both run)."""
    net = tiny_config(dropout=0.0, window=8, first_filters=4, down_layers=(1,), up_layers=(1,))
    variables = init_variables(net, jax.random.key(0))
    windows = jnp.asarray(rng.random((2, 8, 8, 1)) < 0.4, jnp.float32)

    def grads(kernel_gradient):
        model = FCDenseNet(net, kernel_gradient=kernel_gradient)

        def loss(params):
            out, _ = model.apply(
                {"params": params, "batch_stats": variables["batch_stats"]},
                windows,
                train=True,
                mutable=["batch_stats"],
            )
            return jnp.sum(out[:, 1:7, 2:6] ** 2)

        jaxpr = str(jax.make_jaxpr(loss)(variables["params"]))
        custom = jaxpr.count("custom_vjp_call")
        return jax.jit(jax.grad(loss))(variables["params"]), (custom, jaxpr.count("conv_general_dilated"))

    (cpu, cpu_convs), (xla, xla_convs) = grads("cpu"), grads("xla")
    # Every convolution of the network follows the choice: all 7 custom with "cpu", none with "xla".
    assert cpu_convs == (7, 7) and xla_convs == (0, 7)
    assert_trees_close(cpu, xla, rtol=1e-4, atol=1e-6, what="gradients")


def test_auto_follows_the_backend():
    assert jax.default_backend() == "cpu"
    assert conv_general_dilated_for("auto") is flax_conv_same
    assert conv_general_dilated_for("xla") is lax.conv_general_dilated
    with pytest.raises(ValueError, match="kernel_gradient"):
        conv_general_dilated_for("gpu")
