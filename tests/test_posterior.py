import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import loop_posterior, random_prior

import bff_jax
from bff_jax import posterior, uniform_prior


def test_matches_loop(rng):
    prior = random_prior(rng, (4, 5), 8)
    counts = rng.integers(0, 6, (4, 5, 8)) * (rng.random((4, 5, 1)) < 0.6)
    out = posterior(prior, counts, 5.0)
    assert out.shape == (4, 5, 8) and out.dtype == jnp.float32
    np.testing.assert_allclose(out, loop_posterior(prior, counts, 5.0), rtol=1e-6)
    np.testing.assert_allclose(out.sum(-1), 1.0, rtol=1e-6)


def test_exported_at_top_level():
    assert bff_jax.posterior is posterior
    compiled = posterior.lower(jnp.ones(8) / 8, jnp.zeros(8), 5.0).compile()
    q = jnp.arange(8.0)
    np.testing.assert_allclose(compiled(jnp.ones(8) / 8, q, 5.0), posterior(jnp.ones(8) / 8, q, 5.0), rtol=1e-6)


def test_zero_counts_give_prior_and_alpha_zero_gives_floor_field(rng):
    prior = random_prior(rng, (3,), 8)
    counts = np.zeros((3, 8))
    counts[1] = [2, 0, 0, 2, 0, 0, 0, 0]
    np.testing.assert_allclose(posterior(prior, counts, 5.0)[0], prior[0], rtol=1e-6)
    ff = posterior(prior, counts, 0.0)
    assert np.all(np.isfinite(ff))
    np.testing.assert_allclose(ff[0], prior[0], rtol=1e-6)
    np.testing.assert_allclose(ff[1], [0.5, 0, 0, 0.5, 0, 0, 0, 0])


def test_many_observations_approach_floor_field(rng):
    prior = random_prior(rng, (), 8)
    counts = np.array([1e7, 0, 0, 0, 0, 0, 0, 1e7])
    np.testing.assert_allclose(posterior(prior, counts, 5.0), counts / 2e7, atol=1e-6)


@pytest.mark.parametrize(
    "prior_shape, counts_shape, alpha_shape, out_shape",
    [
        ((8,), (4, 5, 8), (), (4, 5, 8)),
        ((4, 5, 8), (8,), (), (4, 5, 8)),
        ((4, 5, 8), (4, 5, 8), (4, 5), (4, 5, 8)),
        ((1, 5, 8), (4, 1, 8), (4, 1), (4, 5, 8)),
    ],
)
def test_broadcasting(rng, prior_shape, counts_shape, alpha_shape, out_shape):
    prior = random_prior(rng, prior_shape[:-1], 8)
    counts = rng.integers(0, 5, counts_shape)
    alpha = rng.uniform(0.5, 10, alpha_shape)
    out = posterior(prior, counts, alpha)
    assert out.shape == out_shape
    p = np.broadcast_to(prior, out_shape)
    q = np.broadcast_to(counts, out_shape)
    a = np.broadcast_to(alpha, out_shape[:-1])
    np.testing.assert_allclose(out, loop_posterior(p, q, a), rtol=1e-5)


def test_per_cell_alpha_matches_loop(rng):
    prior = random_prior(rng, (6,), 4)
    counts = rng.integers(0, 4, (6, 4))
    alpha = rng.uniform(0, 3, 6)
    expected = [loop_posterior(prior[i], counts[i], alpha[i]) for i in range(6)]
    np.testing.assert_allclose(posterior(prior, counts, alpha), np.stack(expected), rtol=1e-5)


def test_inside_outer_jit_vmap_grad(rng):
    prior = jnp.asarray(random_prior(rng, (5,), 8), jnp.float32)
    counts = jnp.asarray(rng.integers(0, 4, (5, 8)))

    @jax.jit
    def score(alpha, prior):
        return jnp.sum(jnp.log(posterior(prior, counts, alpha)) * counts)

    alpha = 5.0
    g_alpha, g_prior = jax.grad(score, argnums=(0, 1))(alpha, prior)
    eps = 1e-2
    numeric = (score(alpha + eps, prior) - score(alpha - eps, prior)) / (2 * eps)
    assert np.isfinite(g_alpha) and g_alpha == pytest.approx(float(numeric), rel=1e-2)
    assert g_prior.shape == (5, 8) and np.all(np.isfinite(g_prior))
    batched = jax.vmap(lambda a: posterior(prior, counts, a))(jnp.array([0.0, 1.0, 5.0]))
    assert batched.shape == (3, 5, 8)
    np.testing.assert_allclose(batched[2], posterior(prior, counts, 5.0), rtol=1e-6)


def test_grad_finite_where_no_counts():
    g = jax.grad(lambda a: posterior(jnp.ones(8) / 8, jnp.zeros(8), a)[0])(0.0)
    assert np.isfinite(g)


def test_float64_under_x64():
    with jax.enable_x64(True):
        out = posterior(np.full(8, 1 / 8), np.zeros(8), 5.0)
        assert out.dtype == jnp.float64
        assert uniform_prior(8).dtype == jnp.float64
    assert posterior(np.full(8, 1 / 8), np.zeros(8), 5.0).dtype == jnp.float32


@pytest.mark.parametrize(
    "prior, counts, alpha, message",
    [
        (np.full(8, 1 / 8), np.zeros(8), -1.0, "alpha: must be >= 0"),
        (np.full(8, 1 / 8), np.zeros(8), np.nan, "alpha: must be finite"),
        (np.array([1.5, -0.5, 0, 0, 0, 0, 0, 0]), np.zeros(8), 5.0, "negative"),
        (np.full(8, 0.2), np.zeros(8), 5.0, "do not sum to 1"),
        (np.full(8, np.nan), np.zeros(8), 5.0, "NaN"),
        (np.full(8, 1 / 8), np.zeros(4), 5.0, "k=8 bins but counts has k=4"),
        (np.full(8, 1 / 8), -np.ones(8), 5.0, "counts: 8 entries are negative"),
        (np.full((3, 8), 1 / 8), np.zeros((4, 8)), 5.0, "do not broadcast"),
        (np.full((3, 8), 1 / 8), np.zeros((3, 8)), np.ones(8), "alpha of shape .8,. does not fit the cells .3,."),
        (np.full(8, 1 / 8), np.zeros(8), np.ones(3), "alpha of shape .3,. does not fit the cells"),
        (np.full((2, 2, 8), 1 / 8), np.zeros((2, 2, 8)), np.ones((2, 2, 1)), "without the k axis"),
        (np.float32(1.0), np.zeros(8), 5.0, "last axis"),
        (np.full(8, 1 / 8), np.zeros(8), 1e39, "too large"),
        (np.full(8, 1 / 8), np.zeros(8), "5", "alpha: must be a number"),
        (np.full(8, 1 / 8), np.zeros(8), [5.0], "alpha: must be a number"),
        (np.full(8, 1 / 8), np.zeros(8), True, "alpha: must be a number >= 0 or an array of them, not a bool"),
        (np.full(8, 1 / 8), np.zeros(8), np.ones(8, bool), "not a bool"),
        (np.full(8, 1 / 8), np.zeros(8), None, "alpha: must be a number >= 0 or an array of them .not a NoneType"),
        (np.full(8, 1 / 8), np.full(8, 1e39), 5.0, "counts: 1e.39 is too large"),
        (np.array(["a"] * 8), np.zeros(8), 5.0, "prior: must be real numbers"),
    ],
)
def test_bad_input(prior, counts, alpha, message):
    with pytest.raises(ValueError, match=message):
        posterior(prior, counts, alpha)


def test_a_half_precision_prior_is_computed_in_float32():
    out = posterior(np.full(8, 1 / 8, np.float16), np.full(8, 10_000, np.int32), 5.0)  # float16 overflows at 65504
    assert out.dtype == jnp.float32
    np.testing.assert_allclose(out, 0.125, rtol=1e-6)


def test_uniform_prior():
    u = uniform_prior(8, (2, 3))
    assert u.shape == (2, 3, 8)
    np.testing.assert_allclose(u.sum(-1), 1.0)


def test_lists_are_read_and_counts_beyond_int32_refused():
    got = posterior([0.125] * 8, [2, 0, 0, 0, 0, 0, 0, 0], 8.0)
    np.testing.assert_allclose(got, [0.3] + [0.1] * 7, rtol=1e-6)  # (q + alpha p) / (N + alpha)
    with pytest.raises(ValueError, match="beyond the int32 counts"):
        posterior(np.full(8, 0.125), np.array([2**40, 0, 0, 0, 0, 0, 0, 0]), 5.0)
