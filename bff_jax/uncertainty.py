"""How sure a posterior is, per cell: Dirichlet variance and entropy, and the value of one more observation.

A cell whose concentrations are all 0 (alpha 0 and no observations) holds no distribution: NaN there. Bins
of concentration 0 (a prior of 0 there, no observations) hold no mass: a cell's Dirichlet lives on its other
bins. In float32 (JAX's default) the entropy of concentrations past about 1e6 keeps few digits or none (the
log-gamma terms cancel; concrete inputs are warned about); enable `jax_enable_x64` and pass float64 inputs
where such cells matter.
"""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import digamma, gammaln

from bff_jax._checks import is_traced
from bff_jax.posterior import broadcast_dirichlet, checked_dirichlet


def _concentrations(prior, counts, alpha):
    """a = q + alpha prior, (..., k)."""
    prior, counts, alpha = broadcast_dirichlet(prior, counts, alpha)
    return counts + alpha * prior


def posterior_variance(prior, counts, alpha):
    """(..., k) variance of each transition probability under Dir(q + alpha prior):
    a_i (a_0 - a_i) / (a_0^2 (a_0 + 1)). Sum over the last axis for one number per cell.

    Args:
      prior, counts, alpha: as in `bff_jax.posterior` (checked where concrete)."""
    return _variance(*checked_dirichlet(prior, counts, alpha, "posterior_variance"), alpha)


def dirichlet_entropy(prior, counts, alpha):
    """(...,) differential entropy of Dir(a), a = q + alpha prior (nats), over the bins with a_i > 0:
    log B(a) + (a_0 - k) psi(a_0) - sum_i (a_i - 1) psi(a_i), k the number of those bins.

    Args:
      prior, counts, alpha: as in `bff_jax.posterior` (checked where concrete)."""
    prior, counts = checked_dirichlet(prior, counts, alpha, "dirichlet_entropy")
    _warn_cancelling("dirichlet_entropy", prior, counts, alpha)
    return _entropy(prior, counts, alpha)


def expected_information_gain(prior, counts, alpha):
    """(...,) mutual information (nats) between the cell's transition probabilities
    and the direction of one more person observed there:
    H(m) - E[H(d)], with m = a / a_0 and E[d_i log d_i] = m_i (psi(a_i + 1) - psi(a_0 + 1)).
    Large where the model would learn most from one more observation: where to collect data next.

    Args:
      prior, counts, alpha: as in `bff_jax.posterior` (checked where concrete)."""
    prior, counts = checked_dirichlet(prior, counts, alpha, "expected_information_gain")
    _warn_cancelling("expected_information_gain", prior, counts, alpha)
    return _information_gain(prior, counts, alpha)


# Past it float32 log-gamma and digamma terms cancel: an information gain 0.2 % off at 1e4, 4 % at 1e5 (of a
# float64 one), an entropy 0.02 and 0.14 nats off; past 1e6 few digits are left, or none.
FLOAT32_CONCENTRATION = 1e4


def _warn_cancelling(what: str, prior, counts, alpha) -> None:
    """A warning where concrete float32 inputs reach concentrations whose entropy float32 cannot give."""
    if is_traced(prior, counts, alpha) or jnp.result_type(prior, counts, float) == jnp.float64:
        return
    total = float(np.max(np.asarray(counts, np.float64).sum(-1) + np.asarray(alpha, np.float64), initial=0.0))
    if total > FLOAT32_CONCENTRATION:
        warnings.warn(
            f"{what}: concentrations up to {total:.3g} in float32: past {FLOAT32_CONCENTRATION:.0e} the result loses "
            "digits (a percent of an information gain at 1e5; all of them past 1e6); enable jax_enable_x64 and pass "
            "float64 inputs",
            stacklevel=3,
        )


@jax.jit
def _variance(prior, counts, alpha):
    a = _concentrations(prior, counts, alpha)
    a0 = a.sum(-1, keepdims=True)
    return a * (a0 - a) / (a0**2 * (a0 + 1))


@jax.jit
def _entropy(prior, counts, alpha):
    a = _concentrations(prior, counts, alpha)
    positive = a > 0  # a bin of concentration 0 holds no mass: the Dirichlet lives on the others
    a0, k = a.sum(-1), positive.sum(-1)
    safe = jnp.where(positive, a, 1.0)
    log_b = jnp.where(positive, gammaln(safe), 0.0).sum(-1) - gammaln(a0)
    return log_b + (a0 - k) * digamma(a0) - jnp.where(positive, (safe - 1) * digamma(safe), 0.0).sum(-1)


@jax.jit
def _information_gain(prior, counts, alpha):
    a = _concentrations(prior, counts, alpha)
    a0 = a.sum(-1, keepdims=True)
    m = a / a0
    predictive_entropy = -jnp.sum(jnp.where(m > 0, m * jnp.log(jnp.where(m > 0, m, 1.0)), 0.0), -1)
    expected_entropy = -jnp.sum(m * (digamma(a + 1) - digamma(a0 + 1)), -1)
    return predictive_entropy - expected_entropy
