"""Choosing the concentration alpha from data: empirical Bayes and held-out likelihood."""

from __future__ import annotations

import functools
import warnings

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import gammaln

from bff_jax._checks import check_counts, check_prior, check_prior_fits, real_array, scalar, whole
from bff_jax.defaults import DEFAULT_ALPHA
from bff_jax.errors import InputError
from bff_jax.posterior import dirichlet_posterior_mean

LOG_ALPHA_GRID = jnp.linspace(np.log(1e-2), np.log(1e4), 241)
# Empirical Bayes starts on every 5th point (a factor of 1.33 apart), then bisects within one of them.
_EB_GRID = LOG_ALPHA_GRID[::5]
# The weak log-normal prior of `fit_alpha` around DEFAULT_ALPHA: sd of log alpha (a factor of e^2 = 7.4 either way).
ALPHA_SIGMA = 2.0


# Below this x, log_rising_factorial takes the plain difference of lgamma values (both small, so no digits are
# lost); from it on, Stirling's series, whose truncation error there is below 1e-8.
_STIRLING_FROM = 10.0


def log_rising_factorial(x, q):
    """log Gamma(x + q) - log Gamma(x), without the cancellation of two large lgamma values.

    Exactly 0 where q = 0. For x >= 10 the difference of Stirling's series,
    written with log1p so that every term is small relative to the result;
    below, lgamma(x + q) - lgamma(x), where lgamma(x) is small. In float32 the
    relative error stays near the dtype's epsilon for any alpha, where the
    plain difference loses all digits once alpha is in the thousands.

    Args:
      x: (...) > 0.
      q: (...) >= 0, counts (not necessarily whole).
    """
    x, q = jnp.broadcast_arrays(*(jnp.asarray(v, jnp.result_type(x, q, float)) for v in (x, q)))
    small = x < _STIRLING_FROM
    z = jnp.where(small, _STIRLING_FROM, x)
    zq = z + q
    stirling = (z - 0.5) * jnp.log1p(q / z) + q * jnp.log(zq) - q + (1 / zq - 1 / z) / 12 - (1 / zq**3 - 1 / z**3) / 360
    xs = jnp.where(small, x, 1.0)
    plain = gammaln(xs + q) - gammaln(xs)
    return jnp.where(q > 0, jnp.where(small, plain, stirling), 0.0)


def dirichlet_multinomial_log_marginals(prior, counts, alpha):
    """(...,) log p(sequence of observations in the cell | alpha * prior), per cell.

    sum_i R(alpha p_i, q_i) - R(alpha, N), R(x, q) = lgamma(x + q) - lgamma(x)
    (`log_rising_factorial`; the probability of the observed sequence; the
    multinomial coefficient does not depend on alpha).

    Args:
      prior: (..., k) probabilities (entries > 0 where counts > 0).
      counts: (..., k) counts.
      alpha: scalar or (...) concentration >= 0; at 0 the limit, log p_i for a cell whose observations all
        fall in bin i, minus infinity for one whose observations differ (0 for a cell without any).
    """
    prior = jnp.asarray(prior)
    counts = jnp.asarray(counts, prior.dtype)
    alpha = jnp.broadcast_to(jnp.asarray(alpha, prior.dtype), counts.shape[:-1])
    positive = alpha > 0
    safe = jnp.where(positive, alpha, 1.0)  # the limit's cells: no lgamma(0) - lgamma(0), in values or gradients
    a = safe[..., None] * prior
    per_bin = log_rising_factorial(jnp.where(counts > 0, a, 1.0), counts)
    regular = per_bin.sum(-1) - log_rising_factorial(safe, counts.sum(-1))
    bins = (counts > 0).sum(-1)
    one_bin = jnp.log(jnp.sum(jnp.where(counts > 0, prior, 0.0), -1))
    limit = jnp.where(bins == 0, 0.0, jnp.where(bins == 1, one_bin, -jnp.inf))
    return jnp.where(positive, regular, limit)


def dirichlet_multinomial_log_marginal(prior, counts, alpha):
    """The sum over cells of `dirichlet_multinomial_log_marginals`: what empirical Bayes maximises."""
    return jnp.sum(dirichlet_multinomial_log_marginals(prior, counts, alpha))


@jax.jit
def empirical_bayes_alpha(prior, counts, sigma=ALPHA_SIGMA):
    """Unchecked, traceable kernel of `fit_alpha`: prior and counts (..., k) of one shape, sigma a scalar."""
    k = counts.shape[-1]
    counts = jnp.asarray(counts, prior.dtype)
    return empirical_bayes_alpha_entries(prior.reshape(-1), counts.reshape(-1), counts.reshape(-1, k).sum(-1), sigma)


@jax.jit
def empirical_bayes_alpha_entries(prior_entries, count_entries, cell_totals, sigma=ALPHA_SIGMA):
    """`empirical_bayes_alpha` from the (cell, bin) entries alone: (m,) prior values and counts of any entries
    that include every non-zero count, and (c,) the totals N of the cells; entries and cells without counts
    add exactly 0, so a caller may leave them out (traceable)."""
    centre = jnp.log(DEFAULT_ALPHA)

    def f(la):
        alpha = jnp.exp(la)
        per_bin = log_rising_factorial(jnp.where(count_entries > 0, alpha * prior_entries, 1.0), count_entries)
        marginal = per_bin.sum() - log_rising_factorial(alpha, cell_totals).sum()
        return marginal - 0.5 * ((la - centre) / sigma) ** 2

    # The objective's values are sums of terms as large as the counts: in float32 they lose every digit that
    # tells one alpha from the next once cells hold 1e5 observations. Its derivative keeps them, so the grid is
    # compared by the trapezoid integral of the derivative, and the maximum found by bisecting its root.
    # One grid point at a time: a vmap would hold (grid, ..., k) at once, and callers vmap this over many maps.
    slope = jax.grad(f)
    slopes = jax.lax.map(slope, _EB_GRID)
    rise = jnp.cumsum(0.5 * (slopes[1:] + slopes[:-1]) * jnp.diff(_EB_GRID))
    best = jnp.argmax(jnp.concatenate([jnp.zeros(1, rise.dtype), rise]))
    last = _EB_GRID.size - 1

    def bisect(bounds, _):
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        up = slope(mid) > 0
        return (jnp.where(up, mid, lo), jnp.where(up, hi, mid)), None

    bounds = (_EB_GRID[jnp.maximum(best - 1, 0)], _EB_GRID[jnp.minimum(best + 1, last)])
    (lo, hi), _ = jax.lax.scan(bisect, bounds, None, length=30)
    return jnp.exp(0.5 * (lo + hi))


def fit_alpha(prior, counts, sigma: float | None = ALPHA_SIGMA) -> float:
    """The global alpha of highest posterior density: Dirichlet-multinomial marginal likelihood times a weak prior.

    The prior on alpha is log-normal around the paper's alpha = 5 with
    `sigma` (natural-log units; None: none, the plain marginal likelihood).
    It matters only where the counts say little, e.g. a handful of people,
    whose repeated observations of one cell share a direction and would
    otherwise drive alpha to the grid's lower end. A log-spaced grid over
    [0.01, 10^4], compared by the integral of the marginal's derivative, then
    bisection of the derivative's root on log alpha. The marginal's values
    lose their digits in float32 once cells hold 1e5 observations; its
    derivative (without cancellation, `log_rising_factorial`) does not, so
    float32 finds the float64 optimum.

    Args:
      prior: (..., k) or (k,) prior.
      counts: (..., k) counts; cells without observations do not matter.
        Effective counts (`bff_jax.effective_counts`) count people instead.
      sigma: spread of the prior on log alpha, > 0, or None.
    """
    check_prior(prior)
    check_counts(counts)
    check_prior_fits(prior, counts)
    check_sigma(sigma)
    prior = jnp.asarray(prior, jnp.result_type(float))
    counts = jnp.asarray(counts)
    prior = jnp.broadcast_to(prior, counts.shape)
    if float(counts.sum()) == 0:
        raise InputError("fit_alpha: counts are all zero; there is nothing to fit")
    if bool(jnp.any((prior <= 0) & (counts > 0))):
        raise InputError(
            "prior: 0 in a bin with counts; the marginal likelihood is 0 for every alpha (mix the prior with uniform)"
        )
    alpha = float(empirical_bayes_alpha(prior, counts, jnp.inf if sigma is None else float(sigma)))
    low, high = (float(np.exp(LOG_ALPHA_GRID[i])) for i in (0, -1))
    if not low * 1.001 < alpha < high / 1.001:
        warnings.warn(
            f"fit_alpha: the optimum is the end of the search, alpha {alpha:.4g} (the grid spans {low:g} to "
            f"{high:g}): the counts ask for {'less' if alpha < 1 else 'more'} (a weak prior, sigma, holds it)",
            stacklevel=2,
        )
    return alpha


SIGMA_MIN = 1e-3  # below it the weak prior's curvature overflows float32


def check_sigma(sigma) -> None:
    """InputError unless sigma (the weak prior's spread on log alpha) is a number >= SIGMA_MIN, inf, or None."""
    if sigma is None:
        return
    requirement = f"must be a number >= {SIGMA_MIN:g} (or None: no prior on alpha)"
    scalar(sigma, "sigma", lambda v: v >= SIGMA_MIN, requirement, finite=False)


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


MAX_STEPS = 100_000  # Adam steps of a per-cell fit at most (1,500 by default; 2^31 would run for days)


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
    if not whole(steps, 1, MAX_STEPS):
        raise InputError(f"steps: a whole number of Adam steps from 1 to {MAX_STEPS:,}, got {steps!r:.60}")
    counts = jnp.asarray(counts)
    prior = jnp.broadcast_to(jnp.asarray(prior, jnp.result_type(float)), counts.shape)
    if feature is not None:
        feature = real_array(feature, "feature")
        try:
            feature = np.broadcast_to(feature, counts.shape[:-1])
        except ValueError:
            raise InputError(f"feature: shape {feature.shape} does not fit the cells {counts.shape[:-1]}") from None
    feature = entropy_feature(prior) if feature is None else jnp.asarray(feature, prior.dtype)
    init = jnp.array([jnp.log(fit_alpha(prior, counts)), 0.0], prior.dtype)
    params = _fit_feature(prior, counts, feature, init, steps)
    return np.asarray(params), np.asarray(alpha_from_feature(params, feature))


@jax.jit
def heldout_log_scores(prior, counts, heldout):
    """(grid,) the log probability of the held-out counts under the posterior from `counts`, at each alpha of
    LOG_ALPHA_GRID (traceable; one grid point at a time, so memory stays that of one map)."""

    def score(la):
        d = dirichlet_posterior_mean(prior, counts, jnp.exp(la))
        return jnp.sum(jnp.where(heldout > 0, heldout * jnp.log(jnp.where(heldout > 0, d, 1.0)), 0.0))

    return jax.lax.map(score, LOG_ALPHA_GRID)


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
    if np.shape(heldout_counts) != np.shape(counts):
        raise InputError(
            f"heldout_counts: expected the counts' shape {np.shape(counts)}, got {np.shape(heldout_counts)}"
        )
    counts = jnp.asarray(counts)
    prior = jnp.broadcast_to(jnp.asarray(prior, jnp.result_type(float)), counts.shape)
    held = jnp.asarray(heldout_counts, prior.dtype)
    if float(held.sum()) == 0:
        raise InputError("fit_alpha_heldout: no held-out observations")
    scores = heldout_log_scores(prior, counts, held)
    if not np.isfinite(np.asarray(scores)).any():
        raise InputError(
            "fit_alpha_heldout: every alpha gives a held-out observation probability 0 (the prior is 0 where "
            "only held-out observations go): no alpha is better than another"
        )
    return float(jnp.exp(LOG_ALPHA_GRID[jnp.argmax(scores)]))
