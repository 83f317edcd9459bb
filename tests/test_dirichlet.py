"""DirichletMap: the pytree of prior, alpha and counts, its methods under jit/vmap/grad, and its checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import betaln

from bff_jax import DEFAULT_ALPHA, DirichletMap, posterior
from bff_jax.alpha import dirichlet_multinomial_log_marginal
from bff_jax.uncertainty import dirichlet_entropy, expected_information_gain, posterior_variance


@pytest.fixture
def dm(rng):
    prior = rng.dirichlet(np.ones(8), (3, 4))
    return DirichletMap.create(prior, rng.uniform(0.5, 9, (3, 4)), rng.integers(0, 6, (3, 4, 8)))


def test_create_defaults_shapes_and_dtypes(rng):
    m = DirichletMap.create(rng.dirichlet(np.ones(8), (3, 4)))
    assert m.prior.shape == m.counts.shape == (3, 4, 8) and m.shape == (3, 4) and m.k == 8
    assert m.prior.dtype == jnp.float32 and m.counts.dtype == jnp.int32 and m.alpha.shape == ()
    assert float(m.alpha) == DEFAULT_ALPHA and int(m.n_observations().sum()) == 0
    one = DirichletMap.create(np.full(8, 1 / 8), 2.0, np.ones((2, 5, 8), np.int32))
    assert one.prior.shape == (2, 5, 8)  # one (k,) prior serves the whole map
    np.testing.assert_array_equal(one.mean(), np.full((2, 5, 8), 1 / 8))


def test_methods_are_the_functions(dm):
    p, q, a = dm.prior, dm.counts, dm.alpha
    np.testing.assert_allclose(dm.mean(), posterior(p, q, a), rtol=1e-6)
    np.testing.assert_allclose(dm.variance(), posterior_variance(p, q, a), rtol=1e-6)
    np.testing.assert_allclose(dm.entropy(), dirichlet_entropy(p, q, a), rtol=1e-6)
    np.testing.assert_allclose(dm.information_gain(), expected_information_gain(p, q, a), rtol=1e-6)
    np.testing.assert_allclose(dm.concentrations(), np.asarray(q) + np.asarray(a)[..., None] * np.asarray(p), rtol=1e-6)
    np.testing.assert_array_equal(dm.n_observations(), np.asarray(q).sum(-1))
    assert dm.mean().shape == dm.variance().shape == (3, 4, 8)
    assert dm.entropy().shape == dm.information_gain().shape == dm.log_marginal().shape == (3, 4)
    assert float(dm.log_marginal().sum()) == pytest.approx(float(dirichlet_multinomial_log_marginal(p, q, a)), rel=1e-5)


def test_log_marginal_is_the_beta_binomial_sequence_probability(rng):
    """k = 2: p(sequence with q0, q1) = B(q0 + a p0, q1 + a p1) / B(a p0, a p1), per cell, against a plain loop."""
    prior = rng.dirichlet(np.ones(2), 5)
    counts = rng.integers(0, 7, (5, 2))
    alpha = rng.uniform(0.5, 6, 5)
    got = DirichletMap.create(prior, alpha, counts).log_marginal()
    for c in range(5):
        a = alpha[c] * prior[c]
        want = betaln(counts[c, 0] + a[0], counts[c, 1] + a[1]) - betaln(a[0], a[1])
        assert float(got[c]) == pytest.approx(want, rel=1e-4), c


def test_update_adds_counts_and_keeps_prior_and_alpha(dm, rng):
    more = rng.integers(0, 4, (3, 4, 8)).astype(np.int32)
    up = dm.update(more)
    np.testing.assert_array_equal(up.counts, np.asarray(dm.counts) + more)
    assert up.counts.dtype == jnp.int32 and up.prior is dm.prior and up.alpha is dm.alpha
    np.testing.assert_allclose(up.mean(), posterior(dm.prior, np.asarray(dm.counts) + more, dm.alpha), rtol=1e-6)
    np.testing.assert_array_equal(dm.with_alpha(0.0).mean(), posterior(dm.prior, dm.counts, 0.0))


def test_a_pytree_under_jit_vmap_and_grad(dm, rng):
    leaves, tree = jax.tree_util.tree_flatten(dm)
    back = jax.tree_util.tree_unflatten(tree, leaves)
    assert len(leaves) == 3 and all(getattr(back, f) is getattr(dm, f) for f in ("prior", "alpha", "counts"))
    more = rng.integers(0, 4, (3, 4, 8))
    jitted = jax.jit(lambda m, c: m.update(c))(dm, more)
    assert isinstance(jitted, DirichletMap)
    np.testing.assert_array_equal(jitted.counts, dm.update(more).counts)
    np.testing.assert_allclose(jax.jit(DirichletMap.mean)(dm), dm.mean(), rtol=1e-6)
    # vmap over a stack of maps (e.g. one per day) equals a loop over them.
    stack = jax.tree_util.tree_map(lambda *v: jnp.stack(v), dm, dm.update(more), dm.with_alpha(np.ones((3, 4))))
    for method in (DirichletMap.mean, DirichletMap.entropy, DirichletMap.information_gain, DirichletMap.log_marginal):
        batched = jax.vmap(method)(stack)
        for i, m in enumerate((dm, dm.update(more), dm.with_alpha(np.ones((3, 4))))):
            np.testing.assert_allclose(batched[i], method(m), rtol=1e-5, err_msg=f"{method.__name__} {i}")
    # Empirical Bayes by gradient: d/d alpha of the log marginal, against a central difference.
    f = lambda a: dm.with_alpha(a).log_marginal().sum()
    g = float(jax.grad(f)(3.0))
    assert g == pytest.approx(float(f(3.0 + 1e-2) - f(3.0 - 1e-2)) / 2e-2, rel=1e-2)


def test_create_rejects_bad_input(rng):
    prior = rng.dirichlet(np.ones(8), (2, 3))
    for kwargs, message in (
        ({"prior": prior * 2}, "prior: 6 of 6 rows do not sum to 1"),
        ({"prior": 0.5}, r"prior: expected shape \(..., k\)"),
        ({"counts": -np.ones((2, 3, 8))}, "counts: 48 entries are negative"),
        ({"counts": np.ones((2, 3, 4))}, r"counts: expected shape \(..., 8\)"),
        ({"counts": np.ones((2, 3, 8), bool)}, "counts: must be real numbers, got bool"),
        ({"alpha": -1.0}, "alpha: must be >= 0"),
        ({"alpha": 1e39}, "too large"),
        ({"alpha": "5"}, "alpha: must be a number >= 0"),
        ({"alpha": np.ones(5)}, r"alpha: shape \(5,\) does not fit the cells \(2, 3\)"),
        ({"alpha": np.ones((2, 3, 1))}, "without the k axis"),
        ({"prior": prior.astype(np.complex64) + 0.5j}, "prior: complex numbers are not allowed"),
        ({"alpha": 5.0 + 1j}, "alpha: complex numbers are not allowed"),
        ({"counts": np.full((2, 3, 8), 2**32 + 5, np.int64)}, r"counts: 4,294,967,301 at \(0, 0, 0\) is beyond"),
    ):
        args = {"prior": prior, "alpha": 5.0, "counts": None} | kwargs
        with pytest.raises(ValueError, match=message):
            DirichletMap.create(**args)


def test_update_checks_concrete_counts(dm):
    with pytest.raises(ValueError, match="counts: 1 entries are negative"):
        dm.update(np.zeros((3, 4, 8), np.int32) - (np.arange(8) == 3) * np.eye(1, 12, dtype=np.int32).reshape(3, 4, 1))
    for shape in ((2, 3, 4, 8), (3, 4, 4), (4, 3, 8)):
        with pytest.raises(ValueError, match=rf"counts: shape \({', '.join(map(str, shape))}\) does not fit the map's"):
            dm.update(np.ones(shape, np.int32))
    full = DirichletMap.create(dm.prior, 5.0, np.full((3, 4, 8), 2**31 - 1, np.int32) * (np.arange(8) == 0))
    with pytest.raises(ValueError, match="counts after the update: 2,147,483,648 at"):
        full.update(np.ones((3, 4, 8), np.int32) * (np.arange(8) == 0))
    with pytest.raises(ValueError, match=r"counts after the update: the cell \(0, 0\) holds 2,147,483,648 obs"):
        full.update(np.ones((3, 4, 8), np.int32) * (np.arange(8) == 1))  # every entry fits, the cell's total not
    quarter = np.array([2**30] * 3 + [0] * 5, np.int32)
    with pytest.raises(ValueError, match="counts: the cell \\(\\) holds 3,221,225,472 observations, beyond the int32"):
        DirichletMap.create(np.full(8, 1 / 8), 1.0, quarter)  # its n_observations would wrap to -1,073,741,824
    np.testing.assert_array_equal(dm.update(np.ones(8, np.int32)).counts, np.asarray(dm.counts) + 1)  # (k,) broadcasts


@pytest.mark.parametrize("dtype", [np.int8, np.uint8, np.int16, np.uint16, np.float16, jnp.bfloat16])
def test_narrow_counts_add_without_wrapping(dtype):
    prior = np.full(8, 1 / 8)
    one = np.array([100, 0, 0, 0, 0, 0, 0, 3], dtype)
    twice = DirichletMap.create(prior, 5.0, one).update(one)
    assert np.asarray(twice.counts).dtype in (np.int32, np.float32)
    np.testing.assert_array_equal(twice.counts, [200, 0, 0, 0, 0, 0, 0, 6])
    assert float(twice.mean()[0]) == pytest.approx((200 + 5 / 8) / 211, rel=1e-6)
    many = DirichletMap.create(prior, 5.0, np.array([70_000] + [0] * 7, np.int32)).update(np.zeros(8, dtype))
    assert float(many.n_observations()) == 70_000  # int32 + float16 is float16 in JAX: 70,000 would be inf
    wide = posterior(prior.astype(dtype) if jnp.issubdtype(dtype, jnp.floating) else prior, one, 5.0)
    assert wide.dtype == jnp.float32 and float(wide[0]) == pytest.approx((100 + 5 / 8) / 108, rel=1e-3)


def test_float32_counts_past_their_exact_range_warn_on_update():
    big = DirichletMap.create(np.full(8, 1 / 8), 5.0, np.full(8, 1e8, np.float32))
    with pytest.warns(UserWarning, match="float32 counts reach 1e\\+08; past 16,777,216"):
        big.update(np.ones(8, np.int32))
    exact = DirichletMap.create(np.full(8, 1 / 8), 5.0, np.full(8, 2**24, np.int32))
    with pytest.warns(UserWarning, match="float32 counts reach 1.678e\\+07"):  # int32 + float32 is float32
        exact.update(np.eye(8, dtype=np.float32)[0])


def test_a_bfloat16_softmax_prior_is_taken_at_its_rounding_and_made_to_sum_to_one():
    logits = np.random.default_rng(3).normal(size=(20, 8))
    prior = jax.nn.softmax(jnp.asarray(logits, jnp.bfloat16), -1)  # rows sum to 1 within about 0.005
    dm = DirichletMap.create(prior, 5.0)
    assert dm.prior.dtype == jnp.float32 and float(jnp.abs(dm.prior.sum(-1) - 1).max()) < 1e-6
    mean = posterior(prior, np.zeros((20, 8), np.int32), 5.0)
    assert mean.dtype == jnp.float32 and float(jnp.abs(mean.sum(-1) - 1).max()) < 1e-6
    with pytest.raises(ValueError, match="rows do not sum to 1"):
        DirichletMap.create(jnp.full(8, 0.1, jnp.bfloat16), 5.0)  # 0.8 is no rounding
    off = np.full((1, 8), 1 / 8)
    off[0, 0] += 0.05
    for bad in (jnp.zeros((2, 1024), jnp.float16), jnp.zeros((2, 128), jnp.bfloat16), jnp.asarray(off, jnp.bfloat16)):
        with pytest.raises(ValueError, match="rows do not sum to 1"):  # a row of 0, or 1.05, is no rounding either
            posterior(bad, np.zeros(bad.shape, np.int32), 5.0)
    near = np.full((2, 8), 1 / 8)
    near[:, 0] += 0.0004
    half = posterior(near.astype(np.float16), np.zeros((2, 8), np.float32), 5.0)  # float32 counts too
    assert float(jnp.abs(half.sum(-1) - 1).max()) < 1e-6
    from bff_jax.scores import scores_from_counts

    model = jax.nn.softmax(jax.random.normal(jax.random.key(0), (4, 4, 8)).astype(jnp.bfloat16), -1)
    assert np.isfinite(scores_from_counts(model, np.ones((4, 4, 8), np.int32), 128).log_score)
