"""Time-of-day maps: periods of timestamps, counts with a time axis, the hierarchical posterior."""

import datetime

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import loop_counts

from bff_jax import periods
from bff_jax.alpha import fit_alpha
from bff_jax.grid import Grid
from bff_jax.posterior import posterior


def test_period_index_hours_of_the_day_with_an_offset():
    utc = np.array([0.0, 3599.9, 3600.0, 15 * 3600 + 5, 86_400 * 3 + 7200.5])
    np.testing.assert_array_equal(periods.period_index(utc), [0, 0, 1, 15, 2])
    local = periods.period_index(utc, utc_offset_s=9 * 3600)  # ATC: Japan, UTC+9
    assert local.dtype == np.int32
    np.testing.assert_array_equal(local, [9, 9, 10, 0, 11])
    np.testing.assert_array_equal(periods.period_index([0, 1799, 1800, 7000], period_s=1800), [0, 0, 1, 3])
    edges = periods.period_index([0.6, 0.3, 0.59, 86_400 - 1e-11], period_s=0.2)  # 0.6 / 0.2 is 2.9999999999999996
    np.testing.assert_array_equal(edges, [3, 1, 2, 0])  # an edge to rounding starts its period; the day's end is 0
    unix = periods.period_index([1_351_036_800.6, 1_351_036_800.3], period_s=0.2)  # whole days later: the same
    np.testing.assert_array_equal(unix, [3, 1])
    assert periods.n_periods() == 24 and periods.n_periods(900) == 96
    with pytest.raises(ValueError, match="does not divide"):
        periods.n_periods(7000)
    with pytest.raises(ValueError, match="not finite"):
        periods.period_index([0, np.nan])
    with pytest.raises(ValueError, match="period_s"):
        periods.period_index([0], period_s=0)


def test_period_index_matches_the_calendar_hour():
    rng = np.random.default_rng(3)
    times = rng.uniform(1.3e9, 1.4e9, 300)
    for offset_h in (0, 9, -5.5):
        zone = datetime.timezone(datetime.timedelta(hours=offset_h))
        hours = [datetime.datetime.fromtimestamp(t, zone).hour for t in times]
        np.testing.assert_array_equal(periods.period_index(times, utc_offset_s=offset_h * 3600), hours)


def test_period_counts_match_a_plain_loop_per_period():
    rng = np.random.default_rng(0)
    grid = Grid((-1.0, 2.0), 0.5, (5, 7))
    n = 400
    x, y, a = rng.uniform(-1.5, 3, n), rng.uniform(1.5, 5, n), rng.uniform(-7, 7, n)
    t = rng.integers(0, 4, n)
    got = periods.period_counts(grid, x, y, a, t, 4, 8)
    assert got.shape == (4, 5, 7, 8) and got.dtype == jnp.int32
    for p in range(4):
        m = t == p
        np.testing.assert_array_equal(got[p], loop_counts(grid, x[m], y[m], a[m], 8))
    with pytest.raises(ValueError, match=r"periods: must lie in 0\.\.2"):
        periods.period_counts(grid, x, y, a, t, 3)
    with pytest.raises(ValueError, match="periods: expected"):
        periods.period_counts(grid, x, y, a, t[:-1], 4)


def loop_hierarchy(prior, counts, alpha, alpha_t, base):
    out = np.empty(counts.shape)
    for t in range(counts.shape[0]):
        c = base + counts.sum(0) - counts[t]
        for idx in np.ndindex(counts.shape[1:-1]):
            m = (c[idx] + alpha * prior[idx]) / (c[idx].sum() + alpha)
            out[(t, *idx)] = (counts[(t, *idx)] + alpha_t[t] * m) / (counts[(t, *idx)].sum() + alpha_t[t])
    return out


def test_hierarchical_posterior_matches_a_plain_loop():
    rng = np.random.default_rng(1)
    prior = rng.dirichlet(np.ones(8), (3, 4))
    counts = rng.integers(0, 6, (5, 3, 4, 8))
    base = rng.integers(0, 3, (3, 4, 8))
    alpha_t = rng.uniform(0.5, 20, 5)
    got = periods.hierarchical_posterior(prior, counts, 4.0, alpha_t, base)
    assert got.shape == (5, 3, 4, 8)
    np.testing.assert_allclose(got, loop_hierarchy(prior, counts, 4.0, alpha_t, base), rtol=1e-5)
    no_base = periods.hierarchical_posterior(prior, counts, 4.0, alpha_t)
    np.testing.assert_allclose(no_base, loop_hierarchy(prior, counts, 4.0, alpha_t, 0), rtol=1e-5)
    jitted = jax.jit(periods.hierarchical_posterior)(prior, counts, 4.0, alpha_t, base)
    np.testing.assert_allclose(jitted, got, rtol=1e-6)


def test_hierarchical_update_reduces_to_the_flat_one_for_one_period():
    rng = np.random.default_rng(2)
    prior = rng.dirichlet(np.ones(8), (6, 5))
    counts = rng.integers(0, 9, (1, 6, 5, 8))
    for alpha_t in (0.0, 3.0, 40.0):
        got = periods.hierarchical_posterior(prior, counts, 5.0, alpha_t)
        np.testing.assert_allclose(got[0], posterior(prior, counts[0], alpha_t), rtol=1e-6)
    m = periods.all_day_maps(prior, counts, 5.0)
    np.testing.assert_allclose(m[0], prior, rtol=1e-6)  # one period: the all-day map is the learned prior
    fitted = periods.fit_period_alphas(m, counts)
    assert fitted.shape == (1,) and fitted[0] == pytest.approx(fit_alpha(prior, counts[0]))


def test_fit_period_alphas_default_for_periods_without_data_and_errors():
    prior = np.full((2, 2, 8), 1 / 8)
    counts = np.zeros((3, 2, 2, 8), int)
    counts[1, 0, 0, 2] = 7
    counts[1, 1, 1] = 1
    m = periods.all_day_maps(prior, counts, 5.0)
    alphas = periods.fit_period_alphas(m, counts, default=5.0)
    assert alphas.shape == (3,) and alphas[0] == alphas[2] == 5.0 and alphas[1] > 0
    with pytest.raises(ValueError, match="one shape"):
        periods.fit_period_alphas(m[:2], counts)
    with pytest.raises(ValueError, match="alpha_t"):
        periods.hierarchical_posterior(prior, counts, 5.0, np.ones(2))
    with pytest.raises(ValueError, match="base_counts"):
        periods.hierarchical_posterior(prior, counts, 5.0, 1.0, np.zeros((2, 8)))
    with pytest.raises(ValueError, match="counts"):
        periods.hierarchical_posterior(prior, -counts, 5.0, 1.0)


def test_counts_summed_over_periods_past_int32_do_not_wrap():
    """Each period's count is a valid int32; their sum over the day is not."""
    q = np.array([[[2**30, 2**30 - 1, 0, 0]]] * 3, np.int32)
    uniform = np.full(4, 0.25)
    np.testing.assert_allclose(periods.all_day_maps(uniform, q, 5.0)[0, 0], [0.5, 0.5, 0, 0], atol=1e-6)
    np.testing.assert_allclose(periods.hierarchical_posterior(uniform, q, 5.0, 1.0)[0, 0], [0.5, 0.5, 0, 0], atol=1e-6)
