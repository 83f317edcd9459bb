import numpy as np
import pytest
from helpers import loop_counts, loop_likelihood, loop_posterior, random_points, random_prior

from bff_jax import (
    Grid,
    average_likelihood,
    floor_field,
    likelihood_curves,
    likelihood_report,
    percent_of_range,
    sample_sizes,
    transition_counts,
)
from bff_jax.likelihood import FF, UNIFORM

GRID = Grid((0.0, 0.0), 1.0, (5, 7))


@pytest.mark.parametrize("k", [4, 8])
@pytest.mark.parametrize("missing", ["uniform", "skip", "zero"])
def test_average_likelihood_matches_loop(rng, missing, k):
    x, y, a = random_points(rng, GRID, 400, margin=1.0)
    fit = random_points(rng, GRID, 60, margin=0.0)
    model = np.asarray(floor_field(transition_counts(GRID, *fit, k=k)))
    assert (model.sum(-1) == 0).any()  # some cells without a model
    value = average_likelihood(model, GRID, x, y, a, missing=missing)
    assert isinstance(value, float)
    assert value == pytest.approx(loop_likelihood(model, GRID, x, y, a, missing), rel=1e-5)


def test_report_counts(rng):
    model = np.zeros((5, 7, 8))
    model[0, 0] = 1 / 8
    x = np.array([0.5, 1.5, -3.0, 0.2])
    y = np.array([0.5, 0.5, 0.0, 0.9])
    r = likelihood_report(model, GRID, x, y, np.zeros(4))
    assert (r.n_observations, r.n_outside, r.n_no_model) == (4, 1, 1)
    assert r.value == pytest.approx(1 / 8)
    assert likelihood_report(model, GRID, x, y, np.zeros(4), missing="zero").value == pytest.approx(2 / 8 / 4)


def test_bad_likelihood_input():
    model = np.full((5, 7, 8), 1 / 8)
    with pytest.raises(ValueError, match="no observations"):
        average_likelihood(model, GRID, np.zeros(0), np.zeros(0), np.zeros(0))
    with pytest.raises(ValueError, match="missing"):
        average_likelihood(model, GRID, np.zeros(1), np.zeros(1), np.zeros(1), missing="ignore")
    with pytest.raises(ValueError, match="model: expected shape"):
        average_likelihood(model[:2], GRID, np.zeros(1), np.zeros(1), np.zeros(1))


def loop_curves(grid, fit, evaluation, sizes, prior, alpha, missing, k=8):
    fx, fy, fa = fit
    out = {FF: [], UNIFORM: [], "BFF(p)": []}
    uniform = np.full((*grid.shape, k), 1 / k)
    for n in sizes:
        q = loop_counts(grid, fx[:n], fy[:n], fa[:n], k)
        n_c = q.sum(-1, keepdims=True)
        ff = np.where(n_c > 0, q / np.maximum(n_c, 1), 0)
        out[FF].append(loop_likelihood(ff, grid, *evaluation, missing))
        out[UNIFORM].append(loop_likelihood(loop_posterior(uniform, q, alpha), grid, *evaluation, missing))
        out["BFF(p)"].append(loop_likelihood(loop_posterior(prior, q, alpha), grid, *evaluation, missing))
    return out


@pytest.mark.parametrize(("missing", "k"), [("uniform", 8), ("skip", 8), ("zero", 8), ("uniform", 4)])
@pytest.mark.parametrize("same", [True, False])
def test_curves_match_per_observation_loop(rng, missing, same, k):
    fit = random_points(rng, GRID, 300, margin=1.0)
    evaluation = fit if same else random_points(rng, GRID, 250, margin=1.0)
    prior = random_prior(rng, GRID.shape, k)
    sizes = sample_sizes(300, 50)
    curves = likelihood_curves(GRID, fit, evaluation, sizes, {"p": prior}, alpha=3.0, missing=missing, k=k)
    expected = loop_curves(GRID, fit, evaluation, sizes, prior, 3.0, missing, k)
    assert set(curves.values) == set(expected)
    for name, values in expected.items():
        assert curves.values[name].shape == (len(sizes),)
        np.testing.assert_allclose(curves.values[name], values, rtol=1e-5, err_msg=name)
    e_counts = loop_counts(GRID, *evaluation, k)
    n_c = e_counts.sum(-1, keepdims=True)
    upper = loop_likelihood(np.where(n_c > 0, e_counts / np.maximum(n_c, 1), 0), GRID, *evaluation, missing)
    assert curves.upper_bound == pytest.approx(upper, rel=1e-5)
    assert curves.n_eval == len(evaluation[0])
    assert curves.n_eval_outside == len(evaluation[0]) - int(e_counts.sum())


def test_curve_invariants(rng):
    data = random_points(rng, GRID, 1000, margin=0.0)
    curves = likelihood_curves(GRID, data, data, sample_sizes(1000, 200), {"flat": np.full(8, 1 / 8)})
    assert curves.values[UNIFORM][0] == 1 / 8
    assert curves.values[FF][0] == 1 / 8
    assert curves.values[FF][-1] == pytest.approx(curves.upper_bound, rel=1e-6)
    for v in curves.values.values():
        assert np.all(v <= 1.0)
    assert set(curves.to_dict()) >= {"n", "L", "upper_bound", "alpha"}


def test_table_row_and_paper_check():
    assert round(percent_of_range(0.206, 0.125, 0.236), 1) == 73.0
    rng = np.random.default_rng(1)
    data = random_points(rng, GRID, 200, margin=0.0)
    curves = likelihood_curves(GRID, data, data, [0, 100], {"p": random_prior(rng, GRID.shape, 8)})
    row = curves.table(0)
    assert row[UNIFORM]["percent"] == 0.0 and row["upper bound"]["percent"] == 100.0
    expected = percent_of_range(row["BFF(p)"]["L"], 1 / 8, curves.upper_bound)
    assert row["BFF(p)"]["percent"] == pytest.approx(expected)


def test_sample_sizes():
    np.testing.assert_array_equal(sample_sizes(5000), [0, 2000, 4000])
    np.testing.assert_array_equal(sample_sizes(4000), [0, 2000, 4000])
    np.testing.assert_array_equal(sample_sizes(9000, 2000, stop=4500), [0, 2000, 4000])
    np.testing.assert_array_equal(sample_sizes(4500, 2000, include_all=True), [0, 2000, 4000, 4500])
    np.testing.assert_array_equal(sample_sizes(4000, 2000, include_all=True), [0, 2000, 4000])
    np.testing.assert_array_equal(sample_sizes(9000, 2000, stop=4500, include_all=True), [0, 2000, 4000])
    assert sample_sizes(254_982, 2000, stop=140_000, include_all=True)[-1] == 140_000
    assert sample_sizes(0).tolist() == [0]
    np.testing.assert_array_equal(sample_sizes(np.int16(300), every=np.int8(100)), [0, 100, 200, 300])  # no int8 sums
    with pytest.raises(ValueError, match="every"):
        sample_sizes(10, 0)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"priors": {"p": np.full(8, 0.2)}}, "priors\\['p'\\].*sum to 1"),
        ({"priors": {"p": np.full(4, 0.25)}}, "k=4"),
        ({"priors": {"p": np.full((3, 3, 8), 1 / 8)}}, "does not fit the grid"),
        ({"alpha": -1.0}, "alpha"),
        ({"sizes": [0, 99]}, "exceeds"),
        (
            {"evaluation": (np.zeros(0), np.zeros(0), np.zeros(0))},
            "n_eval: must be a whole number of observations >= 1",
        ),
    ],
)
def test_bad_curve_input(rng, kwargs, message):
    data = random_points(rng, GRID, 20, margin=0.0)
    args = {"fit": data, "evaluation": data, "sizes": [0, 10]} | kwargs
    with pytest.raises(ValueError, match=message):
        likelihood_curves(GRID, **args)


@pytest.mark.parametrize(
    "row, message",
    [([1.5] + [0] * 7, "neither all zero"), ([-0.5, 1.5] + [0] * 6, "cell"), ([np.nan] + [0] * 7, "cell")],
)
def test_models_that_are_not_distributions_are_refused(rng, row, message):
    model = np.full((*GRID.shape, 8), 1 / 8)
    model[2, 3] = row
    x, y, a = random_points(rng, GRID, 50, margin=0.0)
    with pytest.raises(ValueError, match=message) as err:
        average_likelihood(model, GRID, x, y, a)
    assert "(2, 3)" in str(err.value)
    model[2, 3] = 0  # an all-zero row is "no model", which is valid
    assert 0 < average_likelihood(model, GRID, x, y, a) < 1


def test_table_percent_is_against_uniform_at_the_same_n():
    from bff_jax import Curves

    values = {FF: np.array([0.1, 0.3]), UNIFORM: np.array([0.125, 0.2]), "BFF(p)": np.array([0.2, 0.3])}
    curves = Curves(
        n=np.array([0, 10]),
        values=values,
        upper_bound=0.4,
        alpha=5.0,
        missing="uniform",
        n_eval=10,
        n_eval_outside=0,
        n_fit=10,
        n_fit_outside=0,
    )
    assert curves.table(1)["BFF(p)"]["percent"] == pytest.approx(100 * (0.3 - 0.2) / (0.4 - 0.2))
    assert curves.table(0)["BFF(p)"]["percent"] == pytest.approx(100 * (0.2 - 0.125) / (0.4 - 0.125))
    with pytest.raises(ValueError, match="index: a whole number below the 2 sample sizes, got 99"):
        curves.table(99)
