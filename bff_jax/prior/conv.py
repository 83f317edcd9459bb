"""Stride-1 SAME convolutions that run fast on CPU, and the switch that picks them.

XLA's CPU convolutions with few output channels (the dense layers' 12 fill
less than one AVX-512 register) run at 11 to 17 % of its matmul rate, and
its weight gradient for them first transposes the activations. Two
replacements, both checked against `lax.conv_general_dilated`:

- `conv_narrow`: a kh x kw convolution to O outputs as one wide product,
  C -> kh * kw * O channels (108 for 3x3 to 12), then kh * kw shifted sums.
  Its custom gradient is wide products too: the output gradient's kh * kw
  shifts stacked to kh * kw * O channels (`_stacked_shifts`), times the
  kernel transposed for the input gradient and against the input for the
  kernel gradient.
- `conv_same`: XLA's forward pass and input gradient with the kernel
  gradient as one contraction over (B, H, W) per kernel tap.

`ConvKernel` names the choice: "narrow" (`conv_narrow` for convolutions of
at most `NARROW_MAX_OUTPUTS` outputs and a kernel wider than 1x1,
`conv_same` for the rest), "cpu" (`conv_same` everywhere), "xla" (XLA's
own) or "auto" (narrow on CPU, xla on GPU and TPU). All give the same
numbers to float rounding.
"""

from __future__ import annotations

from typing import Literal, get_args

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from bff_jax.errors import InputError

_DIMENSIONS = ("NHWC", "HWIO", "NHWC")

ConvKernel = Literal["auto", "narrow", "cpu", "xla"]
CONV_KERNELS: tuple[str, ...] = get_args(ConvKernel)
NARROW_MAX_OUTPUTS = 16


def _conv(x, w):
    return lax.conv_general_dilated(x, w, (1, 1), "SAME", dimension_numbers=_DIMENSIONS)


@jax.custom_vjp
def conv_same(x, w):
    """(B, H, W, C) * (kh, kw, C, O) -> (B, H, W, O), stride 1, SAME zero padding, odd kh and kw."""
    return _conv(x, w)


def _same_forward(x, w):
    return _conv(x, w), (x, w)


def _same_backward(residuals, dy):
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


conv_same.defvjp(_same_forward, _same_backward)


def _as_matrix(w):
    """(kh, kw, C, O) -> (C, kh * kw * O), tap (i, j) in columns (i * kw + j) * O onwards."""
    kh, kw, c, o = w.shape
    return w.transpose(2, 0, 1, 3).reshape(c, kh * kw * o)


def _shifted_sum(z, kh: int, kw: int):
    """y[b, h, w] = sum over taps (i, j) of z[b, h + i - kh // 2, w + j - kw // 2, tap (i, j)'s channels], 0 outside."""
    height, width = z.shape[1:3]
    o = z.shape[-1] // (kh * kw)
    padded = jnp.pad(z, ((0, 0), (kh // 2, kh // 2), (kw // 2, kw // 2), (0, 0)))
    taps = [
        padded[:, i : i + height, j : j + width, (i * kw + j) * o : (i * kw + j + 1) * o]
        for i in range(kh)
        for j in range(kw)
    ]
    return sum(taps[1:], taps[0])


def _stacked_shifts(dy, kh: int, kw: int):
    """(B, H, W, O) -> (B, H, W, kh * kw * O): tap (i, j)'s channels hold dy[b, h - i + kh // 2, w - j + kw // 2].

    Written as one convolution with a fixed 0/1 kernel rather than a
    concatenation of shifted slices: XLA fused dy's producer (in a dense
    block, the sum of the later layers' gradients) into each of the slices
    and computed it kh * kw times over (measured: 3.7 s of a 5 s step).
    """
    o = dy.shape[-1]
    picks = np.zeros((kh, kw, o, kh * kw * o), np.float32)
    for i in range(kh):
        for j in range(kw):
            tap = (i * kw + j) * o
            picks[kh - 1 - i, kw - 1 - j, np.arange(o), tap + np.arange(o)] = 1
    return _conv(dy, jnp.asarray(picks, dy.dtype))


@jax.custom_vjp
def conv_narrow(x, w):
    """(B, H, W, C) * (kh, kw, C, O) -> (B, H, W, O), stride 1, SAME zero padding, odd kh and kw; wide products."""
    kh, kw = w.shape[:2]
    return _shifted_sum(jnp.einsum("bhwc,ck->bhwk", x, _as_matrix(w)), kh, kw)


def _narrow_forward(x, w):
    return conv_narrow(x, w), (x, w)


def _narrow_backward(residuals, dy):
    x, w = residuals
    kh, kw, c, o = w.shape
    stacked = _stacked_shifts(dy, kh, kw)
    dx = jnp.einsum("bhwk,ck->bhwc", stacked, _as_matrix(w))
    dw = jnp.einsum("bhwc,bhwk->ck", x, stacked).reshape(c, kh, kw, o).transpose(1, 2, 0, 3)
    return dx.astype(x.dtype), dw.astype(w.dtype)


conv_narrow.defvjp(_narrow_forward, _narrow_backward)


def _narrow_or_same(x, w):
    kh, kw, _, o = w.shape
    return conv_narrow(x, w) if o <= NARROW_MAX_OUTPUTS and kh * kw > 1 else conv_same(x, w)


def _checked(conv, name: str):
    """`conv` with the signature `flax.linen.Conv(conv_general_dilated=...)` calls.

    Accepts only what the kernels compute (2-D, stride 1, no dilation, one
    feature group, SAME padding, odd kernel) and says which argument is not.
    """

    def conv_general_dilated(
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
            raise InputError(f"{name}: unsupported {', '.join(bad)}")
        return conv(lhs, rhs)

    conv_general_dilated.__name__ = name
    return conv_general_dilated


flax_conv_same = _checked(conv_same, "flax_conv_same")
flax_conv_narrow = _checked(_narrow_or_same, "flax_conv_narrow")


def resolve(kernel: ConvKernel) -> str:
    """ "narrow", "cpu" or "xla": "auto" is "narrow" when `jax.default_backend()` is the CPU, "xla" otherwise."""
    if kernel not in CONV_KERNELS:
        raise InputError(f"conv: must be one of {', '.join(CONV_KERNELS)}, got {kernel!r}")
    if kernel == "auto":
        return "narrow" if jax.default_backend() == "cpu" else "xla"
    return kernel


def conv_general_dilated_for(kernel: ConvKernel = "auto"):
    """The convolution `flax.linen.Conv` should call for this choice (see the module docstring)."""
    return {"narrow": flax_conv_narrow, "cpu": flax_conv_same, "xla": lax.conv_general_dilated}[resolve(kernel)]
