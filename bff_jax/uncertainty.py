"""How sure a posterior is, per cell: Dirichlet variance and entropy, and the value of one more observation.

A cell whose concentrations are all 0 (alpha 0 and no observations) holds no distribution: NaN there. In
float32 (JAX's default) the entropy of concentrations past about 1e6 keeps only a few digits (the log-gamma
terms cancel); enable `jax_enable_x64` and pass float64 inputs where such cells matter.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.scipy.special import digamma, gammaln

from bff_jax.posterior import broadcast_dirichlet


def _concentrations(prior, counts, alpha):
    """a = q + alpha prior, (..., k)."""
    prior, counts, alpha = broadcast_dirichlet(prior, counts, alpha)
    return counts + alpha * prior


@jax.jit
def posterior_variance(prior, counts, alpha):
    """(..., k) variance of each transition probability under Dir(q + alpha prior):
    a_i (a_0 - a_i) / (a_0^2 (a_0 + 1)). Sum over the last axis for one number per cell."""
    a = _concentrations(prior, counts, alpha)
    a0 = a.sum(-1, keepdims=True)
    return a * (a0 - a) / (a0**2 * (a0 + 1))


@jax.jit
def dirichlet_entropy(prior, counts, alpha):
    """(...,) differential entropy of Dir(a), a = q + alpha prior (nats):
    log B(a) + (a_0 - k) psi(a_0) - sum_i (a_i - 1) psi(a_i)."""
    a = _concentrations(prior, counts, alpha)
    a0 = a.sum(-1)
    k = a.shape[-1]
    log_b = gammaln(a).sum(-1) - gammaln(a0)
    return log_b + (a0 - k) * digamma(a0) - ((a - 1) * digamma(a)).sum(-1)


@jax.jit
def expected_information_gain(prior, counts, alpha):
    """(...,) mutual information (nats) between the cell's transition probabilities
    and the direction of one more person observed there:
    H(m) - E[H(d)], with m = a / a_0 and E[d_i log d_i] = m_i (psi(a_i + 1) - psi(a_0 + 1)).
    Large where the model would learn most from one more observation: where to collect data next."""
    a = _concentrations(prior, counts, alpha)
    a0 = a.sum(-1, keepdims=True)
    m = a / a0
    predictive_entropy = -jnp.sum(m * jnp.log(m), -1)
    expected_entropy = -jnp.sum(m * (digamma(a + 1) - digamma(a0 + 1)), -1)
    return predictive_entropy - expected_entropy
