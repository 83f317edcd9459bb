"""The Bayesian floor field: Dirichlet posterior mean of transitions per cell."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from bff_jax._checks import (
    check_alpha,
    check_alpha_type,
    check_counts,
    check_k,
    check_prior,
    check_real,
    is_traced,
    widened_prior,
)
from bff_jax._system import check_memory
from bff_jax.errors import InputError
from bff_jax.grid import MAX_GRID_CELLS


def _float_dtype(*arrays):
    dtype = jnp.result_type(*arrays)
    return dtype if jnp.issubdtype(dtype, jnp.floating) else jnp.result_type(dtype, float)


def broadcast_dirichlet(prior, counts, alpha):
    """prior and counts broadcast to (..., k) and alpha to (..., 1), in one float dtype.

    Broadcasting is part of the contract, so it is made explicit (rank
    promotion may be set to raise).
    """
    dtype = _float_dtype(prior, counts, alpha)
    prior = jnp.asarray(prior, dtype)
    counts = jnp.asarray(counts, dtype)
    alpha = jnp.asarray(alpha, dtype)
    cells = jnp.broadcast_shapes(prior.shape[:-1], counts.shape[:-1], alpha.shape)
    k = prior.shape[-1]
    return (
        jnp.broadcast_to(prior, (*cells, k)),
        jnp.broadcast_to(counts, (*cells, k)),
        jnp.broadcast_to(alpha, cells)[..., None],
    )


def dirichlet_posterior_mean(prior, counts, alpha):
    """(q + alpha * prior) / (N + alpha), the prior where N + alpha == 0.

    Unchecked and traceable: the kernel behind `posterior`.
    """
    prior, counts, alpha = broadcast_dirichlet(prior, counts, alpha)
    n = counts.sum(axis=-1, keepdims=True)
    denom = n + alpha
    ok = denom > 0
    mean = (counts + alpha * prior) / jnp.where(ok, denom, 1)
    return jnp.where(ok, mean, prior)


_posterior_jit = jax.jit(dirichlet_posterior_mean)


def posterior(prior, counts, alpha):
    """Expected transition probabilities of the Dirichlet posterior, jit-compiled.

    E[d[c, i]] = (q[c, i] + alpha[c] * prior[c, i]) / (N_c + alpha[c]), with
    N_c = sum_i q[c, i]. Cells with N_c = 0 give the prior; alpha = 0 gives
    the floor field where N_c > 0 and the prior (never NaN) where N_c = 0.
    Pure and differentiable in prior and alpha; usable inside jit, vmap and grad.
    Concrete inputs are checked (prior rows non-negative summing to 1, counts
    non-negative, alpha >= 0); traced inputs get shape checks only.

    Args:
      prior: (..., k) probabilities; one (k,) vector serves a whole map.
      counts: (..., k) observation counts (int or float).
      alpha: scalar or array broadcasting to the cell axes (...), the concentration
        (a batch of alphas is a jax.vmap away).

    Returns:
      (..., k) expected transitions in the broadcast shape of prior and counts;
      float32, or float64 when x64 is enabled and an input is float64.
    """
    prior, counts = checked_dirichlet(prior, counts, alpha, "posterior")
    return _posterior_jit(prior, counts, alpha)


def checked_dirichlet(prior, counts, alpha, what: str):
    """(prior, counts) of a Dirichlet map's arguments, checked where concrete (`posterior`'s rules; `what`
    names the function in messages), float16 widened to float32."""
    check_alpha_type(alpha)
    for name, value in (("prior", prior), ("counts", counts)):
        if value is None or isinstance(value, (str, bytes, dict, set)):
            raise InputError(f"{name}: must be an array of shape (..., k), got {type(value).__name__}")
    for name, value in (("prior", prior), ("counts", counts)):
        if not is_traced(value):
            check_real(value, name)
    prior, counts = (np.asarray(v) if isinstance(v, (list, tuple)) else v for v in (prior, counts))
    prior_shape, counts_shape, alpha_shape = jnp.shape(prior), jnp.shape(counts), jnp.shape(alpha)
    if len(prior_shape) < 1 or len(counts_shape) < 1:
        raise InputError(
            f"{what}: prior and counts need a last axis of k bins, got shapes {prior_shape} and {counts_shape}"
        )
    if prior_shape[-1] != counts_shape[-1]:
        raise InputError(f"{what}: prior has k={prior_shape[-1]} bins but counts has k={counts_shape[-1]}")
    try:
        cells = jnp.broadcast_shapes(prior_shape[:-1], counts_shape[:-1])
    except ValueError:
        raise InputError(
            f"{what}: prior of shape {prior_shape} and counts of shape {counts_shape} do not broadcast"
        ) from None
    if not _fits(alpha_shape, cells):
        raise InputError(
            f"{what}: alpha of shape {alpha_shape} does not fit the cells {cells} of prior {prior_shape} and "
            f"counts {counts_shape}: alpha is () or one per cell, without the k axis (jax.vmap gives many alphas)"
        )
    if not is_traced(prior):
        check_prior(prior)
    if not is_traced(counts):
        check_counts(counts)
    if not is_traced(alpha):
        check_alpha(alpha)
    prior = widened_prior(prior)  # float16 or bfloat16 rows, made to sum to 1 in float32
    if jnp.finfo(jnp.result_type(prior, counts, float)).bits < 32:  # float16 overflows at 65504 observations
        counts = jnp.asarray(counts, jnp.float32)
    return prior, counts


def _fits(shape: tuple, cells: tuple) -> bool:
    """True if an array of `shape` broadcasts to `cells` without adding or growing axes."""
    try:
        return jnp.broadcast_shapes(cells, shape) == cells
    except ValueError:
        return False


def uniform_prior(k: int = 8, shape: tuple[int, ...] = ()):
    """(*shape, k) float prior with every entry 1/k; shape is a tuple of cell-axis sizes >= 0."""
    k = check_k(k)
    if not isinstance(shape, (tuple, list)) or not all(
        isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n >= 0 for n in shape
    ):
        raise InputError(f"shape: expected a tuple of sizes >= 0 for the cell axes, e.g. (rows, cols), got {shape!r}")
    cells = math.prod(int(n) for n in shape)
    if cells > MAX_GRID_CELLS:
        raise InputError(f"shape: {shape} holds {cells:.3g} cells, more than the {MAX_GRID_CELLS:,} of a grid")
    check_memory(4.0 * cells * k, f"uniform_prior: {cells:,} cells x {k} bins")
    return jnp.full((*shape, k), 1.0 / k, dtype=jnp.result_type(float))


# Ahead-of-time lowering as for any jitted function (the checks run only on calls).
posterior.lower = _posterior_jit.lower  # type: ignore[attr-defined]  # a function attribute, as jit gives
