"""A map of Dirichlets: prior, concentration and counts per cell, as one pytree."""

from __future__ import annotations

import dataclasses
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from bff_jax._checks import (
    check_alpha,
    check_alpha_type,
    check_counts,
    check_prior,
    check_real,
    is_traced,
    narrow_float,
    widened_prior,
)
from bff_jax.alpha import dirichlet_multinomial_log_marginals
from bff_jax.defaults import DEFAULT_ALPHA as DEFAULT_ALPHA
from bff_jax.errors import InputError
from bff_jax.posterior import _fits, dirichlet_posterior_mean
from bff_jax.uncertainty import dirichlet_entropy, expected_information_gain, posterior_variance

_INT32_MAX = int(np.iinfo(np.int32).max)
FLOAT32_EXACT = 2**24  # float32 counts past it no longer add one observation exactly


def _check_int32(counts: np.ndarray, name: str = "counts") -> None:
    """Integer counts, or a cell's total of them, beyond int32 would wrap around in JAX's default integers."""
    if not (np.issubdtype(counts.dtype, np.integer) and counts.size):
        return
    if int(counts.max()) > _INT32_MAX:
        cell = tuple(int(i) for i in np.unravel_index(np.argmax(counts), counts.shape))
        raise InputError(f"{name}: {int(counts.max()):,} at {cell} is beyond the int32 range ({_INT32_MAX:,})")
    totals = counts.sum(-1, dtype=np.int64) if counts.ndim else counts.astype(np.int64)
    if int(totals.max()) > _INT32_MAX:
        cell = tuple(int(i) for i in np.unravel_index(np.argmax(totals), totals.shape))
        raise InputError(
            f"{name}: the cell {cell} holds {int(totals.max()):,} observations, beyond the int32 range ({_INT32_MAX:,})"
        )


def _widened(counts: jax.Array) -> jax.Array:
    """Counts in a dtype whose sums do not overflow: float16 as float32, narrow or unsigned integers as int32
    (values beyond int32 are refused before)."""
    if narrow_float(counts.dtype):
        return counts.astype(jnp.float32)
    if jnp.issubdtype(counts.dtype, jnp.integer) and (
        jnp.iinfo(counts.dtype).bits < 32 or jnp.issubdtype(counts.dtype, jnp.unsignedinteger)
    ):
        return counts.astype(jnp.int32)
    return counts


def _check_alpha_fits(shape: tuple, cells: tuple) -> None:
    if not _fits(shape, cells):
        raise InputError(f"alpha: shape {shape} does not fit the cells {cells}: () or one per cell, without the k axis")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True, eq=False)  # arrays have no single truth value: compare the fields
class DirichletMap:
    """Dir(q + alpha * prior) in every cell: a pytree usable under jit, vmap and grad.

    Build one with `DirichletMap.create` (checks concrete inputs); the
    methods are pure and traceable.

    Attributes:
      prior: (..., k) float, rows summing to 1.
      alpha: () or (...) float concentration >= 0.
      counts: (..., k) observations per cell and direction (int32 unless
        given otherwise; integer counts add exactly; float16 is kept as
        float32 and narrower or unsigned integers as int32).
    """

    prior: jax.Array
    alpha: jax.Array
    counts: jax.Array

    @classmethod
    def create(cls, prior, alpha=DEFAULT_ALPHA, counts=None) -> DirichletMap:
        """A map from a prior (..., k), alpha () or (...), and counts (..., k) (default none).

        Concrete inputs are checked; prior and counts are broadcast to one
        shape. ValueError names the argument that is wrong.
        """
        check_alpha_type(alpha)
        if not is_traced(alpha):
            check_alpha(alpha)  # before a cast to float32 could overflow
        for name, value in (("prior", prior), ("counts", counts)):
            if not is_traced(value) and value is not None:
                check_real(value, name)
        if counts is not None and not is_traced(counts):
            _check_int32(np.asarray(counts))
        try:
            prior = jnp.asarray(prior)
        except (TypeError, ValueError):
            raise InputError(f"prior: must be real numbers of shape (..., k), got {type(prior).__name__}") from None
        if not jnp.issubdtype(prior.dtype, jnp.floating):
            prior = prior.astype(jnp.result_type(jnp.float32, float))
        else:
            if narrow_float(prior.dtype) and not is_traced(prior):
                check_prior(prior)  # at its own rounding, before float32 rows are made to sum to 1
            prior = widened_prior(prior)
        if prior.ndim < 1:
            raise InputError(f"prior: expected shape (..., k), got {prior.shape}")
        counts = jnp.zeros(prior.shape, jnp.int32) if counts is None else jnp.asarray(counts)
        if counts.ndim < 1 or counts.shape[-1] != prior.shape[-1]:
            raise InputError(f"counts: expected shape (..., {prior.shape[-1]}) like the prior, got {counts.shape}")
        if counts.dtype == jnp.bool_ or not jnp.issubdtype(counts.dtype, jnp.number):
            raise InputError(f"counts: expected numbers, got dtype {counts.dtype}")
        counts = _widened(counts)
        alpha = jnp.asarray(alpha, prior.dtype)
        try:
            shape = jnp.broadcast_shapes(prior.shape, counts.shape)
        except ValueError:
            raise InputError(f"shapes do not broadcast: prior {prior.shape}, counts {counts.shape}") from None
        _check_alpha_fits(alpha.shape, shape[:-1])
        if not is_traced(prior, counts):
            check_prior(prior)
            check_counts(counts)
        return cls(jnp.broadcast_to(prior, shape), alpha, jnp.broadcast_to(counts, shape))

    @property
    def k(self) -> int:
        return self.prior.shape[-1]

    @property
    def shape(self) -> tuple[int, ...]:
        """The cell axes (...)."""
        return self.prior.shape[:-1]

    def n_observations(self) -> jax.Array:
        """(...,) observations per cell, N = sum_i q_i."""
        return self.counts.sum(-1)

    def update(self, counts) -> DirichletMap:
        """The posterior after further observations: the counts (..., k) added to those already in.

        Concrete counts are checked: non-negative, broadcasting to the map's
        shape, and (integers) keeping the sum within int32.
        """
        if not is_traced(counts, self.counts):
            check_counts(counts)
            try:
                fits = np.broadcast_shapes(np.shape(counts), self.counts.shape) == self.counts.shape
            except ValueError:
                fits = False
            if not fits:
                raise InputError(f"counts: shape {np.shape(counts)} does not fit the map's {self.counts.shape}")
        before, added = _widened(self.counts), _widened(jnp.asarray(counts))
        if not is_traced(counts, self.counts):
            if np.issubdtype(np.asarray(counts).dtype, np.integer) and jnp.issubdtype(self.counts.dtype, jnp.integer):
                _check_int32(
                    np.asarray(self.counts, np.int64) + np.asarray(counts, np.int64), "counts after the update"
                )
            elif jnp.result_type(before, added) == jnp.float32:
                reach = float(jnp.max(self.counts, initial=0)) + float(np.max(np.asarray(counts), initial=0))
                if reach >= FLOAT32_EXACT:
                    warnings.warn(
                        f"counts: float32 counts reach {reach:.4g}; past {FLOAT32_EXACT:,} an observation more may "
                        "not change them (give integer counts, which add exactly)",
                        stacklevel=2,
                    )
        return dataclasses.replace(self, counts=before + jnp.broadcast_to(added, self.counts.shape))

    def with_alpha(self, alpha) -> DirichletMap:
        """The same prior and counts under another concentration () or (...), checked when concrete."""
        check_alpha_type(alpha)
        if not is_traced(alpha):
            check_alpha(alpha)
        _check_alpha_fits(jnp.shape(alpha), self.shape)
        return dataclasses.replace(self, alpha=jnp.asarray(alpha, self.prior.dtype))

    def concentrations(self) -> jax.Array:
        """(..., k) Dirichlet parameters a = q + alpha * prior."""
        return self.counts + jnp.asarray(self.alpha)[..., None] * self.prior

    def mean(self) -> jax.Array:
        """(..., k) expected transitions (q + alpha prior) / (N + alpha); the prior where N + alpha = 0."""
        return dirichlet_posterior_mean(self.prior, self.counts, self.alpha)

    def variance(self) -> jax.Array:
        """(..., k) variance of each transition probability."""
        return posterior_variance(self.prior, self.counts, self.alpha)

    def entropy(self) -> jax.Array:
        """(...,) differential entropy of each cell's Dirichlet (nats)."""
        return dirichlet_entropy(self.prior, self.counts, self.alpha)

    def information_gain(self) -> jax.Array:
        """(...,) expected information (nats) one more observation in the cell would bring."""
        return expected_information_gain(self.prior, self.counts, self.alpha)

    def log_marginal(self) -> jax.Array:
        """(...,) log probability of each cell's observed sequence under Dir(alpha * prior); at alpha 0 its limit
        (`alpha.dirichlet_multinomial_log_marginals`)."""
        return dirichlet_multinomial_log_marginals(self.prior, self.counts, self.alpha)
