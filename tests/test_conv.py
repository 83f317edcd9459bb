import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import assert_trees_close
from jax import lax

from bff_jax.prior import checkpoints
from bff_jax.prior.conv import (
    NARROW_MAX_OUTPUTS,
    conv_general_dilated_for,
    conv_narrow,
    conv_same,
    flax_conv_narrow,
    flax_conv_same,
    resolve,
)
from bff_jax.prior.nets import FCDenseNet, init_variables, tiny_config


def reference(x, w):
    return lax.conv_general_dilated(x, w, (1, 1), "SAME", dimension_numbers=("NHWC", "HWIO", "NHWC"))


@pytest.mark.parametrize("conv", [conv_same, conv_narrow], ids=["same", "narrow"])
@pytest.mark.parametrize("shape", [(2, 7, 6, 5, 3), (1, 5, 9, 4, 12), (3, 3, 3, 2, 1), (1, 1, 4, 3, 2)])
@pytest.mark.parametrize("kernel", [(3, 3), (1, 1), (5, 3)])
def test_values_and_gradients_match_lax(conv, shape, kernel, rng):
    """Odd sizes, images no larger than the kernel, and SAME padding at every border."""
    b, h, w_, c, o = shape
    x = jnp.asarray(rng.normal(size=(b, h, w_, c)), jnp.float32)
    w = jnp.asarray(rng.normal(size=(*kernel, c, o)), jnp.float32)
    dy = jnp.asarray(rng.normal(size=(b, h, w_, o)), jnp.float32)
    out, vjp = jax.vjp(conv, x, w)
    ref, ref_vjp = jax.vjp(reference, x, w)
    assert out.shape == (b, h, w_, o) and out.dtype == jnp.float32
    np.testing.assert_allclose(out, ref, rtol=1e-5, atol=1e-5)
    for got, want in zip(vjp(dy), ref_vjp(dy), strict=True):
        assert got.shape == want.shape and got.dtype == want.dtype
        np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)


def loop_conv(x, w):
    """y[h, w] = sum over taps (i, j) of x_padded[h + i, w + j] @ w[i, j], one pixel at a time."""
    kh, kw = w.shape[:2]
    xp = np.pad(x, ((0, 0), (kh // 2, kh // 2), (kw // 2, kw // 2), (0, 0)))
    y = np.zeros((*x.shape[:3], w.shape[-1]))
    for b in range(x.shape[0]):
        for h in range(x.shape[1]):
            for v in range(x.shape[2]):
                for i in range(kh):
                    for j in range(kw):
                        y[b, h, v] += xp[b, h + i, v + j] @ w[i, j]
    return y


@pytest.mark.parametrize("conv", [conv_same, conv_narrow], ids=["same", "narrow"])
def test_against_a_plain_loop(conv, rng):
    """Values against a per-pixel loop; the kernel gradient is dw[i, j] = sum of x_padded[h + i, w + j] (outer) dy."""
    x = rng.normal(size=(2, 4, 5, 2))
    w = rng.normal(size=(3, 3, 2, 3))
    dy = rng.normal(size=(2, 4, 5, 3))
    out, vjp = jax.vjp(conv, jnp.asarray(x, jnp.float32), jnp.asarray(w, jnp.float32))
    np.testing.assert_allclose(out, loop_conv(x, w), rtol=1e-5, atol=1e-5)
    dw = np.asarray(vjp(jnp.asarray(dy, jnp.float32))[1])
    xp = np.pad(x, ((0, 0), (1, 1), (1, 1), (0, 0)))
    want = np.zeros((3, 3, 2, 3))
    for i in range(3):
        for j in range(3):
            for b in range(2):
                for h in range(4):
                    for v in range(5):
                        want[i, j] += np.outer(xp[b, h + i, v + j], dy[b, h, v])
    np.testing.assert_allclose(dw, want, rtol=1e-5, atol=1e-5)


def test_narrow_gradients_under_jit(rng):
    """conv_narrow jits, and its custom gradient agrees with lax under jit too."""
    x = jnp.asarray(rng.normal(size=(2, 6, 6, 4)), jnp.float32)
    w = jnp.asarray(rng.normal(size=(3, 3, 4, 12)), jnp.float32)

    def loss(conv):
        return lambda x, w: jnp.sum(jnp.sin(conv(x, w)))

    got = jax.jit(jax.grad(loss(conv_narrow), argnums=(0, 1)))(x, w)
    want = jax.jit(jax.grad(loss(reference), argnums=(0, 1)))(x, w)
    assert_trees_close(got, want, rtol=1e-4, atol=1e-4, what="gradients")


def test_narrow_dispatch_by_output_width():
    """The flax wrapper takes the wide-product kernel up to NARROW_MAX_OUTPUTS outputs with a kernel wider than 1x1."""

    def custom_calls(o, kernel):
        x, w = jnp.zeros((1, 4, 4, 2)), jnp.zeros((*kernel, 2, o))
        return str(jax.make_jaxpr(lambda x, w: flax_conv_narrow(x, w, (1, 1), "SAME"))(x, w))

    assert "conv_narrow" in custom_calls(NARROW_MAX_OUTPUTS, (3, 3))
    assert "conv_same" in custom_calls(NARROW_MAX_OUTPUTS + 1, (3, 3))
    assert "conv_same" in custom_calls(4, (1, 1))


@pytest.mark.parametrize("wrapper", [flax_conv_same, flax_conv_narrow], ids=["same", "narrow"])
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
def test_flax_wrapper_rejects_what_it_does_not_compute(wrapper, kwargs, message):
    args = {"window_strides": (1, 1), "padding": "SAME"} | kwargs
    x, w = jnp.zeros((1, 4, 4, 2)), jnp.zeros((3, 3, 2, 2))
    with pytest.raises(ValueError, match=message):
        wrapper(x, w, args.pop("window_strides"), args.pop("padding"), **args)


@pytest.mark.parametrize("wrapper", [flax_conv_same, flax_conv_narrow], ids=["same", "narrow"])
def test_even_kernel_rejected(wrapper):
    with pytest.raises(ValueError, match="odd kernel"):
        wrapper(jnp.zeros((1, 4, 4, 2)), jnp.zeros((2, 2, 2, 2)), (1, 1), "SAME")


def test_conv_choices_give_the_same_network(rng):
    """NetConfig.conv changes the kernels, not the outputs or gradients (on CPU every choice runs)."""
    net = tiny_config(dropout=0.0, window=8, first_filters=4, down_layers=(1,), up_layers=(1,))
    variables = init_variables(net, jax.random.key(0))
    windows = jnp.asarray(rng.random((2, 8, 8, 1)) < 0.4, jnp.float32)

    def grads(conv):
        model = FCDenseNet(dataclasses.replace(net, conv=conv))

        def loss(params):
            out, _ = model.apply(
                {"params": params, "batch_stats": variables["batch_stats"]},
                windows,
                train=True,
                mutable=["batch_stats"],
            )
            return jnp.sum(out[:, 1:7, 2:6] ** 2)

        jaxpr = str(jax.make_jaxpr(loss)(variables["params"]))
        kernels = (jaxpr.count("conv_narrow"), jaxpr.count("conv_same"), jaxpr.count("conv_general_dilated"))
        return jax.jit(jax.grad(loss))(variables["params"]), kernels

    (narrow, narrow_kernels), (cpu, cpu_kernels), (xla, xla_kernels) = grads("narrow"), grads("cpu"), grads("xla")
    # The 3x3 convolutions (4 outputs) go narrow, the 1x1 ones (transition down, last layer) stay conv_same.
    assert narrow_kernels[0] > 0 and cpu_kernels[0] == 0 and xla_kernels[:2] == (0, 0)
    assert cpu_kernels[1] > 0 and xla_kernels[2] > 0
    assert_trees_close(narrow, xla, rtol=1e-4, atol=1e-6, what="gradients")
    assert_trees_close(cpu, xla, rtol=1e-4, atol=1e-6, what="gradients")


def test_auto_follows_the_backend():
    assert jax.default_backend() == "cpu"
    assert resolve("auto") == "narrow" and conv_general_dilated_for("auto") is flax_conv_narrow
    assert conv_general_dilated_for("cpu") is flax_conv_same
    assert conv_general_dilated_for("xla") is lax.conv_general_dilated
    with pytest.raises(ValueError, match="conv: must be one of"):
        conv_general_dilated_for("gpu")


def test_checkpoints_ignore_the_conv_setting():
    net = tiny_config()
    checkpoints.check_net({"net": dataclasses.replace(net, conv="xla").to_dict()}, net, "here")
    older = {k: v for k, v in net.to_dict().items() if k != "scales"}  # a checkpoint made before multi-scale inputs
    checkpoints.check_net({"net": older}, net, "here")
    with pytest.raises(ValueError, match="growth=4 vs 5"):
        checkpoints.check_net({"net": net.to_dict()}, tiny_config(growth=5), "here")
