from math import lgamma

import jax
import numpy as np
import pytest
from scipy.special import digamma

from bff_jax.uncertainty import dirichlet_entropy, expected_information_gain, posterior_variance


def test_variance_closed_form_and_monte_carlo(rng):
    p = rng.dirichlet(np.ones(8))
    q = rng.integers(0, 5, 8)
    a = q + 3.0 * p
    a0 = a.sum()
    expected = a * (a0 - a) / (a0**2 * (a0 + 1))
    out = posterior_variance(p, q, 3.0)
    assert out.shape == (8,)
    np.testing.assert_allclose(out, expected, rtol=1e-5)
    samples = rng.dirichlet(a, 200_000)
    np.testing.assert_allclose(out, samples.var(0), rtol=0.03)


def test_entropy_known_values():
    # Beta(1, 1) is uniform on [0, 1]: entropy 0.
    assert float(dirichlet_entropy(np.array([0.5, 0.5]), np.zeros(2), 2.0)) == pytest.approx(0.0, abs=1e-6)
    # Beta(2, 2): log B(2, 2) + (4 - 2) psi(4) - 2 (2 - 1) psi(2) = log(1/6) + 2 (psi(4) - psi(2)),
    # with psi(4) - psi(2) = 1/2 + 1/3.
    got = float(dirichlet_entropy(np.array([0.5, 0.5]), np.zeros(2), 4.0))
    assert got == pytest.approx(np.log(1 / 6) + 2 * (1 / 2 + 1 / 3), rel=1e-5)


def test_information_gain_monte_carlo_and_shapes(rng):
    p = rng.dirichlet(np.ones(8))
    q = rng.integers(0, 5, 8)
    a = q + 2.0 * p
    d = rng.dirichlet(a, 400_000)
    m = a / a.sum()
    mc = -(m * np.log(m)).sum() + (d * np.log(d)).sum(1).mean()
    assert float(expected_information_gain(p, q, 2.0)) == pytest.approx(mc, rel=0.02)
    many = expected_information_gain(np.full((3, 4, 8), 1 / 8), rng.integers(0, 9, (3, 4, 8)), 5.0)
    assert many.shape == (3, 4)
    few, lots = expected_information_gain(np.full((2, 8), 1 / 8), np.array([np.zeros(8), np.full(8, 100)]), 5.0)
    assert few > lots  # a cell with no data teaches most
    assert jax.jit(posterior_variance)(p, q, 1.0).shape == (8,)


def test_bins_without_concentration_are_left_out_not_nan():
    """A prior of 0 in bins nobody walked: the Dirichlet lives on the other bins, as with a prior of 1e-12."""
    prior, counts = np.array([0.5, 0.5, 0.0, 0.0]), np.array([3, 1, 0, 0])
    tiny = np.array([0.5, 0.5, 1e-12, 1e-12]) / (1 + 2e-12)
    assert float(expected_information_gain(prior, counts, 2.0)) == pytest.approx(
        float(expected_information_gain(tiny, counts, 2.0)), rel=1e-5
    )
    a = np.array([4.0, 2.0])  # Beta(4, 2) on the two bins with mass
    want = lgamma(4) + lgamma(2) - lgamma(6) + 4 * digamma(6.0) - float(((a - 1) * digamma(a)).sum())
    assert float(dirichlet_entropy(prior, counts, 2.0)) == pytest.approx(want, rel=1e-5)


@pytest.mark.parametrize("function", [posterior_variance, dirichlet_entropy, expected_information_gain])
def test_the_uncertainty_functions_check_their_arguments(function):
    p = np.full(4, 0.25)
    for args, message in (
        (("x", [1, 0, 0, 0], 1.0), "prior: must be an array"),
        ((p, [1, 0, 0, 0], -1.0), "alpha: must be >= 0"),
        ((p, [-1, 0, 0, 0], 1.0), "counts: 1 entries are negative"),
        ((p, np.ones(3), 1.0), f"{function.__name__}: prior has k=4 bins but counts has k=3"),
    ):
        with pytest.raises(ValueError, match=message):
            function(*args)


def test_float32_entropies_that_lose_digits_are_warned_about():
    from bff_jax.uncertainty import dirichlet_entropy, expected_information_gain

    counts = np.random.default_rng(0).multinomial(300_000, [0.6, 0.2, 0.1, 0.05, 0.03, 0.01, 0.005, 0.005])
    for call in (dirichlet_entropy, expected_information_gain):
        with pytest.warns(UserWarning, match=r"concentrations up to 1e\+07 in float32: past 1e\+04"):
            call(np.full(2, 0.5, np.float32), np.zeros(2, np.float32), 1e7)
        with pytest.warns(UserWarning, match=r"concentrations up to 3e\+05 in float32"):
            narrow = call(np.full(8, 1 / 8, np.float32), counts.astype(np.float32), 5.0)  # 9 % off, for the gain
        with jax.enable_x64(True):
            wide = call(np.full(8, 1 / 8), counts.astype(np.float64), np.float64(5.0))
        assert abs(float(narrow) - float(wide)) > 1e-4 * abs(float(wide))  # what the warning is about
