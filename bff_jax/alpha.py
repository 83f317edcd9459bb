"""Choosing the concentration alpha from data: empirical Bayes and held-out likelihood."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import gammaln

from bff_jax._checks import check_counts, check_prior, check_prior_fits
from bff_jax.errors import InputError
from bff_jax.posterior import dirichlet_posterior_mean

LOG_ALPHA_GRID = jnp.linspace(np.log(1e-2), np.log(1e4), 241)


def dirichlet_multinomial_log_marginals(prior, counts, alpha):
    """(...,) log p(sequence of observations in the cell | alpha * prior), per cell.

    lgamma(alpha) - lgamma(N + alpha) + sum_i [lgamma(q_i + alpha p_i) - lgamma(alpha p_i)]
    (the probability of the observed sequence; the multinomial coefficient
    does not depend on alpha).

    Args:
      prior: (..., k) probabilities (entries > 0 where counts > 0).
      counts: (..., k) counts.
      alpha: scalar or (...) concentration > 0.
    """
    prior = jnp.asarray(prior)
    counts = jnp.asarray(counts, prior.dtype)
    alpha = jnp.broadcast_to(jnp.asarray(alpha, prior.dtype), counts.shape[:-1])
    a = alpha[..., None] * prior
    n = counts.sum(-1)
    per_bin = jnp.where(counts > 0, gammaln(counts + a) - gammaln(jnp.where(counts > 0, a, 1.0)), 0.0)
    return gammaln(alpha) - gammaln(n + alpha) + per_bin.sum(-1)


def dirichlet_multinomial_log_marginal(prior, counts, alpha):
    """The sum over cells of `dirichlet_multinomial_log_marginals`: what empirical Bayes maximises."""
    return jnp.sum(dirichlet_multinomial_log_marginals(prior, counts, alpha))


@jax.jit
def empirical_bayes_alpha(prior, counts):
    """Unchecked, traceable kernel of `fit_alpha`: prior and counts (..., k) of one shape."""
    # One grid point at a time: a vmap would hold (grid, ..., k) at once, and callers vmap this over many maps.
    scores = jax.lax.map(lambda la: dirichlet_multinomial_log_marginal(prior, counts, jnp.exp(la)), LOG_ALPHA_GRID)
    start = LOG_ALPHA_GRID[jnp.argmax(scores)]
    # Refine between the grid's neighbours with Newton steps on log alpha.
    f = lambda la: dirichlet_multinomial_log_marginal(prior, counts, jnp.exp(la))
    step = LOG_ALPHA_GRID[1] - LOG_ALPHA_GRID[0]

    def newton(la, _):
        g, h = jax.grad(f)(la), jax.hessian(f)(la)
        la = jnp.where(h < 0, la - g / h, la)
        return jnp.clip(la, start - step, start + step), None

    la, _ = jax.lax.scan(newton, start, None, length=8)
    return jnp.exp(jnp.where(f(la) >= f(start), la, start))


def fit_alpha(prior, counts) -> float:
    """The global alpha maximising the Dirichlet-multinomial marginal likelihood.

    A log-spaced grid over [0.01, 10^4], then Newton steps on log alpha.

    Args:
      prior: (..., k) or (k,) prior.
      counts: (..., k) counts; cells without observations do not matter.
    """
    check_prior(prior)
    check_counts(counts)
    check_prior_fits(prior, counts)
    prior = jnp.asarray(prior, jnp.result_type(float))
    counts = jnp.asarray(counts)
    prior = jnp.broadcast_to(prior, counts.shape)
    if float(counts.sum()) == 0:
        raise InputError("fit_alpha: counts are all zero; there is nothing to fit")
    return float(empirical_bayes_alpha(prior, counts))


def entropy_feature(prior):
    """(...,) normalised entropy of each prior row, in [0, 1]."""
    p = jnp.asarray(prior)
    k = p.shape[-1]
    return -jnp.sum(jnp.where(p > 0, p * jnp.log(jnp.where(p > 0, p, 1.0)), 0.0), -1) / jnp.log(k)


def alpha_from_feature(params, feature):
    """alpha_c = exp(a + b * feature_c); params = (a, b)."""
    return jnp.exp(params[0] + params[1] * feature)


@functools.partial(jax.jit, static_argnames="steps")
def _fit_feature(prior, counts, feature, init, steps: int):
    import optax  # only this fit needs it; `import bff_jax` stays free of optax

    tx = optax.adam(0.05)
    loss = lambda p: (
        -dirichlet_multinomial_log_marginal(prior, counts, alpha_from_feature(p, feature))
        / jnp.maximum(counts.sum(), 1)
    )

    def step(carry, _):
        params, state = carry
        grads = jax.grad(loss)(params)
        updates, state = tx.update(grads, state, params)
        return (optax.apply_updates(params, updates), state), None

    (params, _), _ = jax.lax.scan(step, (init, tx.init(init)), None, length=steps)
    return params


def fit_alpha_per_cell(prior, counts, feature=None, steps: int = 1500) -> tuple[np.ndarray, np.ndarray]:
    """Per-cell alpha_c = exp(a + b * feature_c) by empirical Bayes (optax Adam on a, b).

    Args:
      prior: (..., k); counts: (..., k).
      feature: (...) cell feature; default the prior's normalised entropy.

    Returns:
      (params (a, b), alpha (...)).
    """
    check_prior(prior)
    check_counts(counts)
    check_prior_fits(prior, counts)
    counts = jnp.asarray(counts)
    prior = jnp.broadcast_to(jnp.asarray(prior, jnp.result_type(float)), counts.shape)
    feature = (
        entropy_feature(prior)
        if feature is None
        else jnp.broadcast_to(jnp.asarray(feature, prior.dtype), counts.shape[:-1])
    )
    init = jnp.array([jnp.log(fit_alpha(prior, counts)), 0.0], prior.dtype)
    params = _fit_feature(prior, counts, feature, init, steps)
    return np.asarray(params), np.asarray(alpha_from_feature(params, feature))


@jax.jit
def _heldout_scores(prior, counts, heldout):
    def score(la):
        d = dirichlet_posterior_mean(prior, counts, jnp.exp(la))
        return jnp.sum(jnp.where(heldout > 0, heldout * jnp.log(jnp.where(heldout > 0, d, 1.0)), 0.0))

    return jax.vmap(score)(LOG_ALPHA_GRID)


def fit_alpha_heldout(prior, counts, heldout_counts) -> float:
    """The alpha (on the log grid) whose posterior from `counts` gives the highest
    log predictive likelihood of held-out observations with counts `heldout_counts`.

    The log (a proper score) rather than the paper's average likelihood: the
    average likelihood is linear in the model, rewards overconfidence and
    would drive alpha to 0 wherever a cell has a count.
    """
    check_prior(prior)
    check_counts(counts)
    check_prior_fits(prior, counts)
    check_counts(heldout_counts, "heldout_counts")
    counts = jnp.asarray(counts)
    prior = jnp.broadcast_to(jnp.asarray(prior, jnp.result_type(float)), counts.shape)
    held = jnp.asarray(heldout_counts, prior.dtype)
    if float(held.sum()) == 0:
        raise InputError("fit_alpha_heldout: no held-out observations")
    scores = _heldout_scores(prior, counts, held)
    return float(jnp.exp(LOG_ALPHA_GRID[jnp.argmax(scores)]))
