"""A stride-1 SAME convolution whose kernel gradient is cheap on CPU.

XLA's CPU weight gradient of a convolution with few output channels (the
dense layers' 12) first transposes the activations to (C, H, W, B) and then
runs a poorly shaped convolution; measured here that was about a third of a
train step. `conv_same` keeps XLA's forward pass and input gradient and
computes the kernel gradient as one contraction over (B, H, W) per kernel
tap, with the output gradient shifted instead of the (wider) input.

Which gradient a network uses is a runtime choice (`KernelGradient`), not
part of its configuration: "auto" takes this kernel on CPU and XLA's own
gradient on GPU and TPU, and either gives the same numbers.
"""

from __future__ import annotations

from typing import Literal, get_args

import jax
import jax.numpy as jnp
from jax import lax

_DIMENSIONS = ("NHWC", "HWIO", "NHWC")

KernelGradient = Literal["auto", "cpu", "xla"]
KERNEL_GRADIENTS: tuple[str, ...] = get_args(KernelGradient)


def _conv(x, w):
    return lax.conv_general_dilated(x, w, (1, 1), "SAME", dimension_numbers=_DIMENSIONS)


@jax.custom_vjp
def conv_same(x, w):
    """(B, H, W, C) * (kh, kw, C, O) -> (B, H, W, O), stride 1, SAME zero padding, odd kh and kw."""
    return _conv(x, w)


def _forward(x, w):
    return _conv(x, w), (x, w)


def _backward(residuals, dy):
    x, w = residuals
    dx = jax.vjp(lambda x: _conv(x, w), x)[1](dy)[0]
    kh, kw = w.shape[:2]
    height, width = x.shape[1:3]
    padded = jnp.pad(dy, ((0, 0), (kh // 2, kh // 2), (kw // 2, kw // 2), (0, 0)))
    # dw[i, j] = sum over b, h, w of x[b, h, w] (outer) dy[b, h - i + kh // 2, w - j + kw // 2].
    dw = jnp.stack(
        [
            jnp.stack(
                [
                    jnp.einsum(
                        "bhwc,bhwo->co", x, padded[:, kh - 1 - i : kh - 1 - i + height, kw - 1 - j : kw - 1 - j + width]
                    )
                    for j in range(kw)
                ]
            )
            for i in range(kh)
        ]
    )
    return dx, dw.astype(w.dtype)


conv_same.defvjp(_forward, _backward)


def flax_conv_same(
    lhs,
    rhs,
    window_strides,
    padding,
    *,
    lhs_dilation=None,
    rhs_dilation=None,
    dimension_numbers=None,
    feature_group_count=1,
    precision=None,
):
    """`conv_same` with the signature `flax.linen.Conv(conv_general_dilated=...)` calls.

    Accepts only what `conv_same` computes (2-D, stride 1, no dilation, one
    feature group, SAME padding, odd kernel) and says which argument is not.
    """
    kh, kw = rhs.shape[:2]
    checks = {
        "rank": lhs.ndim == 4,
        "window_strides": tuple(window_strides) == (1, 1),
        "padding": padding == "SAME",
        "lhs_dilation": lhs_dilation in (None, (1, 1)),
        "rhs_dilation": rhs_dilation in (None, (1, 1)),
        "feature_group_count": feature_group_count == 1,
        "precision": precision is None,
        "odd kernel": kh % 2 == 1 and kw % 2 == 1,
        "dimension_numbers": dimension_numbers is None
        or tuple(dimension_numbers) == lax.conv_dimension_numbers(lhs.shape, rhs.shape, _DIMENSIONS),
    }
    bad = [name for name, ok in checks.items() if not ok]
    if bad:
        raise ValueError(f"flax_conv_same: unsupported {', '.join(bad)}")
    return conv_same(lhs, rhs)


def conv_general_dilated_for(kernel_gradient: KernelGradient = "auto"):
    """The convolution `flax.linen.Conv` should call: `flax_conv_same` ("cpu") or `lax.conv_general_dilated` ("xla").

    "auto" follows `jax.default_backend()`: the custom kernel gradient on CPU,
    XLA's own on every other backend.
    """
    if kernel_gradient not in KERNEL_GRADIENTS:
        raise ValueError(f"kernel_gradient: must be one of {', '.join(KERNEL_GRADIENTS)}, got {kernel_gradient!r}")
    if kernel_gradient == "auto":
        kernel_gradient = "cpu" if jax.default_backend() == "cpu" else "xla"
    return flax_conv_same if kernel_gradient == "cpu" else lax.conv_general_dilated
