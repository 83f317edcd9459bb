from math import lgamma

import numpy as np
import pytest
from helpers import random_prior

from bff_jax import Grid, likelihood_curves, posterior, transition_counts
from bff_jax.alpha import (
    dirichlet_multinomial_log_marginal,
    entropy_feature,
    fit_alpha,
    fit_alpha_heldout,
    fit_alpha_per_cell,
    log_rising_factorial,
)
from bff_jax.effective_counts import counts_by_person, effective_counts
from bff_jax.errors import InputError


def sample(rng, prior, alpha, n_per_cell):
    d = np.array([rng.dirichlet(a * p) for a, p in zip(np.broadcast_to(alpha, len(prior)), prior, strict=True)])
    return np.array([rng.multinomial(n, di) for n, di in zip(n_per_cell, d, strict=True)])


@pytest.fixture(scope="module")
def prior():
    return np.random.default_rng(7).dirichlet(np.full(8, 2.0), 3000)


def test_marginal_matches_closed_form(rng):
    p = rng.dirichlet(np.ones(4), 3)
    q = rng.integers(0, 6, (3, 4))
    a = 2.5
    expected = sum(
        lgamma(a) - lgamma(q[c].sum() + a) + sum(lgamma(q[c, i] + a * p[c, i]) - lgamma(a * p[c, i]) for i in range(4))
        for c in range(3)
    )
    assert float(dirichlet_multinomial_log_marginal(p, q, a)) == pytest.approx(expected, rel=1e-5)


@pytest.mark.parametrize("true_alpha", [2.0, 5.0, 20.0])
def test_global_alpha_recovered_within_15_percent(prior, true_alpha):
    rng = np.random.default_rng(int(true_alpha))
    counts = sample(rng, prior, true_alpha, rng.integers(3, 40, len(prior)))
    assert fit_alpha(prior, counts) == pytest.approx(true_alpha, rel=0.15)


def test_heldout_alpha_recovered_from_the_same_cells(prior):
    rng = np.random.default_rng(3)
    d = np.array([rng.dirichlet(5.0 * p) for p in prior])
    n = rng.integers(3, 40, len(prior))
    fit = np.array([rng.multinomial(k, di) for k, di in zip(n, d, strict=True)])
    held = np.array([rng.multinomial(k, di) for k, di in zip(n, d, strict=True)])
    assert fit_alpha_heldout(prior, fit, held) == pytest.approx(5.0, rel=0.25)


def test_per_cell_alpha_recovered(prior):
    rng = np.random.default_rng(4)
    feature = rng.random(len(prior))
    true = np.exp(0.5 + 2.0 * feature)
    counts = sample(rng, prior, true, rng.integers(3, 40, len(prior)))
    params, alpha = fit_alpha_per_cell(prior, counts, feature=feature)
    assert alpha.shape == (len(prior),)
    assert np.median(np.abs(alpha / true - 1)) < 0.2
    assert params[1] == pytest.approx(2.0, abs=0.6)
    assert entropy_feature(np.full((2, 8), 1 / 8)).shape == (2,)


def test_bad_input(prior):
    with pytest.raises(ValueError, match="all zero"):
        fit_alpha(prior, np.zeros_like(prior))
    with pytest.raises(ValueError, match="no held-out"):
        fit_alpha_heldout(prior, np.ones_like(prior), np.zeros_like(prior))
    with pytest.raises(ValueError, match="sum to 1"):
        fit_alpha(prior * 2, np.ones_like(prior))


def test_curves_with_fitted_alpha(rng):
    grid = Grid((0.0, 0.0), 1.0, (4, 4))
    x, y = rng.uniform(0, 4, 3000), rng.uniform(0, 4, 3000)
    a = np.where(x < 2, 0.0, np.pi) + rng.normal(0, 0.3, 3000)
    curves = likelihood_curves(grid, (x, y, a), (x, y, a), [0, 100, 1000, 3000], alpha="fit")
    assert curves.alpha == "fit" and curves.alphas["BFF(uniform)"].shape == (4,)
    assert curves.values["BFF(uniform)"][0] == 0.125
    fixed = likelihood_curves(grid, (x, y, a), (x, y, a), [0, 100, 1000, 3000], alpha=5.0)
    np.testing.assert_array_equal(fixed.alphas["BFF(uniform)"], 5.0)
    # Sharp flows: the fitted alpha is small and tracks the data faster than alpha = 5.
    assert curves.values["BFF(uniform)"][1] > fixed.values["BFF(uniform)"][1]


def test_the_fit_refines_between_grid_points(prior):
    """The fitted alpha is the marginal's maximum to 0.1 %, finer than the 6 % steps of the starting grid.

    (The optimum here, 7.18, is 1.4 % from the nearest grid point, 7.08; float32 sums of lgamma are flat to
    about 1e-3 at the top, hence 0.1 %.)
    """
    rng = np.random.default_rng(7)
    counts = sample(rng, prior, 7.3, rng.integers(3, 40, len(prior)))
    fine = np.exp(np.linspace(np.log(0.5), np.log(100.0), 40001))
    scores = [float(dirichlet_multinomial_log_marginal(prior, counts, a)) for a in fine[::100]]
    best = fine[::100][int(np.argmax(scores))]
    window = fine[(fine > best / 1.02) & (fine < best * 1.02)]
    scores = [float(dirichlet_multinomial_log_marginal(prior, counts, a)) for a in window]
    assert fit_alpha(prior, counts) == pytest.approx(window[int(np.argmax(scores))], rel=1e-3)


def test_fitted_alpha_uses_the_first_n_observations_not_the_evaluation_set(rng):
    grid = Grid((0.0, 0.0), 1.0, (3, 3))
    fit_xy = (rng.uniform(0, 3, 2000), rng.uniform(0, 3, 2000), rng.normal(0.0, 0.4, 2000))
    eval_xy = (rng.uniform(0, 3, 2000), rng.uniform(0, 3, 2000), rng.uniform(-3, 3, 2000))
    p = np.random.default_rng(3).dirichlet(np.ones(8), grid.shape)
    curves = likelihood_curves(grid, fit_xy, eval_xy, [0, 500, 2000], {"p": p}, alpha="fit")
    for t, n in enumerate([500, 2000]):
        counts = transition_counts(grid, fit_xy[0][:n], fit_xy[1][:n], fit_xy[2][:n])
        assert curves.alphas["BFF(p)"][t + 1] == pytest.approx(fit_alpha(p, counts), rel=1e-4)


def test_fitted_alpha_in_curves_ignores_cells_without_fit_counts(prior):
    """The curves fit alpha only over the cells the fit reaches; the alpha is the whole grid's."""
    rng = np.random.default_rng(11)
    grid = Grid((0.0, 0.0), 1.0, (30, 100))
    p = prior.reshape(30, 100, 8)
    counts = np.zeros((30, 100, 8), np.int64)
    counts[:, :20] = sample(rng, p[:, :20].reshape(-1, 8), 6.0, rng.integers(2, 30, 600)).reshape(30, 20, 8)
    cells = np.argwhere(counts.sum(-1) > 0)
    per_cell = counts[tuple(cells.T)]
    x = np.repeat(cells[:, 1] + 0.5, per_cell.sum(-1))
    y = np.repeat(cells[:, 0] + 0.5, per_cell.sum(-1))
    a = np.concatenate([np.repeat(np.arange(8) * np.pi / 4, c) for c in per_cell])
    order = rng.permutation(x.size)
    x, y, a = x[order], y[order], a[order]
    # The evaluation set covers the whole grid, the cells the fit never reaches too.
    ev = (rng.uniform(0, 100, 5000), rng.uniform(0, 30, 5000), rng.uniform(-3, 3, 5000))
    sizes = [0, x.size // 3, x.size]
    curves = likelihood_curves(grid, (x, y, a), ev, sizes, {"p": p}, alpha="fit")
    np.testing.assert_array_equal(transition_counts(grid, x, y, a), counts)
    for t, n in enumerate(sizes[1:]):
        first = transition_counts(grid, x[:n], y[:n], a[:n])
        assert curves.alphas["BFF(p)"][t + 1] == pytest.approx(fit_alpha(p, first), rel=1e-3)
    assert curves.alphas["BFF(p)"][2] == pytest.approx(6.0, rel=0.3)
    # Each observation its own person: effective counts are the counts, and so is the fit.
    people = likelihood_curves(
        grid, (x, y, a), ev, sizes, {"p": p}, alpha="fit-people", fit_person_id=np.arange(x.size)
    )
    np.testing.assert_allclose(people.alphas["BFF(p)"], curves.alphas["BFF(p)"], rtol=1e-3)
    # No fit observation on the grid: nothing is fitted, and the models are the priors.
    off = likelihood_curves(grid, (x + 200, y, a), ev, sizes, {"p": p}, alpha="fit")
    assert np.all(np.isfinite(off.alphas["BFF(p)"]))
    np.testing.assert_allclose(off.values["BFF(p)"], off.values["BFF(p)"][0], rtol=1e-6)


def test_fits_name_mismatched_shapes():
    prior, counts = np.full((4, 5, 8), 1 / 8), np.ones((5, 4, 8), np.int32)
    for fit in (fit_alpha, fit_alpha_per_cell, lambda p, c: fit_alpha_heldout(p, c, c)):
        with pytest.raises(ValueError, match=r"prior of shape \(4, 5, 8\) does not fit counts of shape \(5, 4, 8\)"):
            fit(prior, counts)


def test_fit_people_curves_match_a_loop_over_effective_counts(rng):
    grid = Grid((0.0, 0.0), 1.0, (3, 4))
    n = 1500
    pid = np.repeat(np.arange(n // 5), 5)  # five sightings per person, close together
    x = np.repeat(rng.uniform(0, 4, n // 5), 5) + rng.normal(0, 0.2, n)
    y = np.repeat(rng.uniform(0, 3, n // 5), 5) + rng.normal(0, 0.2, n)
    a = np.repeat(rng.normal(0.0, 0.8, n // 5), 5)
    p = np.random.default_rng(4).dirichlet(np.ones(8), grid.shape)
    sizes = [0, 40, 400, 1500]
    curves = likelihood_curves(grid, (x, y, a), (x, y, a), sizes, {"p": p}, alpha="fit-people", fit_person_id=pid)
    plain = likelihood_curves(grid, (x, y, a), (x, y, a), sizes, {"p": p}, alpha="fit")
    np.testing.assert_allclose(curves.values["FF"], plain.values["FF"], rtol=1e-6)
    assert curves.alpha == "fit-people"
    e = transition_counts(grid, x, y, a)
    for t, m in enumerate(sizes[1:], start=1):
        q, people = counts_by_person(grid, pid[:m], x[:m], y[:m], a[:m])
        q_eff = effective_counts(q, people)
        alpha = fit_alpha(p, q_eff)
        assert curves.alphas["BFF(p)"][t] == pytest.approx(alpha, rel=2e-3)  # float32 q_eff against float64
        model = posterior(p, q_eff, curves.alphas["BFF(p)"][t])
        inside = int(np.asarray(e).sum())
        expected = (float(np.sum(np.asarray(e) * np.asarray(model))) + (n - inside) / 8) / n
        assert curves.values["BFF(p)"][t] == pytest.approx(expected, rel=1e-5)
    assert curves.alphas["BFF(p)"][2] > plain.alphas["BFF(p)"][2]  # repeats no longer read as agreement
    with pytest.raises(ValueError, match="fit_person_id"):
        likelihood_curves(grid, (x, y, a), (x, y, a), sizes, {"p": p}, alpha="fit-people")


def test_log_rising_factorial_matches_a_float64_loop_where_lgamma_differences_lose_their_digits(rng):
    x = np.float32(np.exp(rng.uniform(np.log(1e-3), np.log(1e5), 500)))
    q = np.float32(np.concatenate([rng.integers(0, 2000, 400), rng.uniform(0, 4, 100)]))
    got = np.asarray(log_rising_factorial(x, q), np.float64)
    want = np.array([lgamma(float(a) + float(b)) - lgamma(float(a)) for a, b in zip(x, q)])
    assert got.dtype == np.float64 and got.shape == (500,)
    np.testing.assert_allclose(got, want, rtol=2e-6, atol=1e-5)
    assert np.all(got[q == 0] == 0)


def test_the_marginal_is_exact_at_large_alpha_so_the_fit_finds_the_float64_optimum(rng):
    prior = random_prior(rng, (400,), 8)
    counts = np.zeros((400, 8))
    seen = rng.random(400) < 0.2
    counts[seen] = rng.multinomial(6, [1 / 8] * 8, seen.sum())

    def loop(alpha):
        total = 0.0
        for p, q in zip(np.asarray(prior, np.float64), counts):
            total += lgamma(alpha) - lgamma(q.sum() + alpha)
            total += sum(lgamma(qi + alpha * pi) - lgamma(alpha * pi) for pi, qi in zip(p, q) if qi > 0)
        return total

    for alpha in (0.05, 5.0, 4731.5, 9000.0):
        assert float(dirichlet_multinomial_log_marginal(prior, counts, alpha)) == pytest.approx(loop(alpha), abs=0.02)
    grid = np.exp(np.linspace(np.log(0.01), np.log(1e4), 600))
    best = grid[int(np.argmax([loop(a) for a in grid]))]
    assert fit_alpha(prior, counts, sigma=None) == pytest.approx(best, rel=0.05)


@pytest.mark.parametrize("per_cell", [1e5, 1e7])
def test_the_fit_finds_the_float64_optimum_when_cells_hold_millions_of_observations(per_cell):
    """The marginal's values carry no digits to tell alphas apart in float32 there; the fit must not use them."""
    shares = np.random.default_rng(0).dirichlet(np.full(8, 2.0), size=20)
    counts = np.round(shares * per_cell)
    prior = np.full(8, 1 / 8)

    def loop(alpha):
        total = -0.5 * ((np.log(alpha) - np.log(5.0)) / 2.0) ** 2  # the weak prior of fit_alpha's default sigma
        for q in counts:
            total += lgamma(alpha) - lgamma(q.sum() + alpha)
            total += sum(lgamma(qi + alpha / 8) - lgamma(alpha / 8) for qi in q if qi > 0)
        return total

    grid = np.exp(np.linspace(np.log(10.0), np.log(30.0), 2001))
    best = grid[int(np.argmax([loop(a) for a in grid]))]
    assert fit_alpha(prior, counts.astype(np.int64)) == pytest.approx(best, rel=1e-3)


def test_counting_people_and_the_weak_prior_keep_a_handful_of_people_from_driving_alpha_to_the_floor(rng):
    prior = random_prior(rng, (30,), 8)
    counts = np.zeros((30, 8))
    counts[np.arange(30), rng.integers(0, 8, 30)] = 6  # each cell: one person, seen six times, one direction
    assert fit_alpha(prior, counts) < 0.05  # six "independent" draws that always agree: alpha collapses
    # Counted as people, each cell holds one draw, whose probability p_i does not depend on alpha: the weak prior
    # alone decides, and it says the paper's alpha.
    people = effective_counts(counts, np.ones(30))
    assert fit_alpha(prior, people) == pytest.approx(5.0, rel=0.01)
    with pytest.raises(InputError, match="sigma"):
        fit_alpha(prior, counts, sigma=0)


def test_the_marginal_at_alpha_zero_is_its_limit():
    from bff_jax.alpha import dirichlet_multinomial_log_marginals

    prior = np.array([[0.25, 0.25, 0.3, 0.2]] * 4)
    counts = np.array([[3, 0, 0, 0], [0, 0, 2, 0], [1, 1, 0, 0], [0, 0, 0, 0]])
    at_zero = np.asarray(dirichlet_multinomial_log_marginals(prior, counts, 0.0))
    near = np.asarray(dirichlet_multinomial_log_marginals(prior, counts, 1e-7))
    np.testing.assert_allclose(at_zero[[0, 1, 3]], near[[0, 1, 3]], atol=1e-5)  # log 0.25, log 0.3, 0
    assert at_zero[2] == -np.inf and near[2] < -15  # two bins: impossible in the limit


def test_an_optimum_at_the_end_of_the_search_is_warned_about():
    uniform = np.full(4, 0.25)
    with pytest.warns(UserWarning, match=r"fit_alpha: the optimum is the end of the search, alpha 1e\+04"):
        fit_alpha(uniform, [[1, 1, 1, 1], [2, 2, 2, 2]], sigma=None)  # uniform counts on a uniform prior: infinity
    assert 5 < fit_alpha(uniform, [[1, 1, 1, 1], [2, 2, 2, 2]]) < 100  # the weak prior holds it, unwarned
