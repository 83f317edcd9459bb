"""Flips and quarter turns of windows, with the direction bins permuted to match."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from bff_jax.errors import InputError


def augment(key, windows, targets):
    """Random flips (each with probability 1/2) then a random quarter turn, per sample.

    Args:
      key: PRNG key.
      windows: (B, h, h, channels) square windows, rows bottom-up.
      targets: (B, k) distributions or counts, k divisible by 4.

    Returns:
      (windows, targets) of the same shapes. Jittable.
    """
    windows, targets = (jnp.asarray(v) if isinstance(v, (list, tuple, np.ndarray)) else v for v in (windows, targets))
    if not (hasattr(windows, "shape") and hasattr(targets, "shape")):
        raise InputError("augment: windows and targets must be arrays")
    if windows.ndim != 4 or windows.shape[1] != windows.shape[2]:
        raise InputError(f"augment: windows must be (B, h, h, channels) square windows, got {windows.shape}")
    if targets.ndim != 2 or targets.shape[0] != windows.shape[0]:
        raise InputError(f"augment: targets must be (B, k), one per window, got {targets.shape} for {windows.shape}")
    if targets.shape[-1] % 4:
        raise InputError(f"augment: quarter turns need k divisible by 4, got k={targets.shape[-1]}")
    b = windows.shape[0]
    kx, ky, kr = jax.random.split(key, 3)
    flip_x = jax.random.bernoulli(kx, 0.5, (b,))
    flip_y = jax.random.bernoulli(ky, 0.5, (b,))
    turns = jax.random.randint(kr, (b,), 0, 4)
    # Broadcast over the batch rather than vmap, so a batch sharded over devices stays sharded.
    windows = jnp.where(flip_x[:, None, None, None], windows[:, :, ::-1], windows)
    windows = jnp.where(flip_y[:, None, None, None], windows[:, ::-1], windows)
    turned = [windows, *(jnp.rot90(windows, k=-q, axes=(1, 2)) for q in (1, 2, 3))]
    windows = sum(jnp.where((turns == q)[:, None, None, None], w, 0) for q, w in enumerate(turned))
    k = targets.shape[-1]
    # new[j] = old[inverse(j)], with inverse(j) = flips(j - turns * k/4) (flips are their own inverse).
    j = (jnp.arange(k)[None, :] - turns[:, None] * (k // 4)) % k
    j = jnp.where(flip_y[:, None], (-j) % k, j)
    j = jnp.where(flip_x[:, None], (k // 2 - j) % k, j)
    return windows, jnp.take_along_axis(targets, j, axis=1)
