import numpy as np
import pytest
from helpers import random_points, random_prior

from bff_jax import Grid, floor_field, posterior, transition_counts
from bff_jax.alpha import fit_alpha
from bff_jax.errors import InputError
from bff_jax.heldout import (
    FF,
    FF_EB,
    FF_ONE,
    UNIFORM,
    bff_name,
    first_appearance_order,
    heldout_curves,
    people_sizes,
    split_people,
)
from bff_jax.scores import score_report

GRID = Grid((0.0, 0.0), 1.0, (4, 5))


def walkers(rng, n_people, per_person=6):
    """(x, y, angles, person_id, time) of people seen per_person times each, in shuffled row order."""
    x, y, a = random_points(rng, GRID, n_people * per_person, margin=0.5)
    person = np.repeat(rng.permutation(1000)[:n_people] + 7, per_person)
    time = np.repeat(rng.uniform(0, 100, n_people), per_person) + np.tile(np.arange(per_person), n_people)
    order = rng.permutation(person.size)
    return x[order], y[order], a[order], person[order], time[order]


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(3)
    obs = walkers(rng, 30)
    prior = random_prior(rng, (*GRID.shape,), 8)
    return obs, np.asarray(prior), rng.uniform(0.2, 30.0, GRID.shape)


@pytest.fixture(scope="module")
def curves(scene):
    obs, prior, alpha_map = scene
    pool = split_people(obs[3], obs[4])
    p = tuple(v[pool] for v in obs)
    e = tuple(v[~pool] for v in obs[:4])
    rules = ("eb", "heldout", 5.0)
    return heldout_curves(GRID, p, e, [0, 1, 4, 15], {"p": prior}, rules, concentrations={"p": alpha_map}), p, e


@pytest.mark.parametrize("how", ["alternate", "random", "time"])
def test_splits_keep_people_whole_and_are_reproducible(rng, how):
    _, _, _, person, time = walkers(rng, 21)
    pool = split_people(person, time, how, seed=4)
    assert pool.dtype == bool and pool.shape == person.shape
    assert not set(person[pool]) & set(person[~pool])
    assert len(set(person[pool])) == 11 and len(set(person[~pool])) == 10
    np.testing.assert_array_equal(pool, split_people(person, time, how, seed=4))
    if how == "alternate":
        order = first_appearance_order(person, time)
        assert set(person[pool]) == set(order[::2])


def test_random_splits_differ_by_seed(rng):
    _, _, _, person, time = walkers(rng, 40)
    assert not np.array_equal(split_people(person, time, "random", 1), split_people(person, time, "random", 2))


def test_first_appearance_order_and_sizes():
    order = first_appearance_order(np.array([5, 3, 5, 9]), np.array([2.0, 1.0, 0.5, 1.0]))
    np.testing.assert_array_equal(order, [5, 3, 9])
    np.testing.assert_array_equal(people_sizes(63), [0, 1, 2, 5, 10, 20, 50, 63])
    np.testing.assert_array_equal(people_sizes(0), [0])


def test_curves_match_models_built_and_scored_one_by_one(curves, scene):
    c, pool, evaluation = curves
    _, prior, alpha_map = scene
    order = first_appearance_order(pool[3], pool[4])
    for t, n in enumerate(c.people):
        first = np.isin(pool[3], order[:n])
        counts = np.asarray(transition_counts(GRID, *(v[first] for v in pool[:3])), np.float64)
        assert c.observations[t] == first.sum()
        models = {
            FF: floor_field(counts),
            FF_ONE: posterior(np.full(8, 1 / 8), counts, 1.0),
            bff_name("p", 5.0): posterior(prior, counts, 5.0),
            bff_name("p", "eb"): posterior(prior, counts, fit_alpha(prior, counts) if n else 5.0),
            bff_name("p", "map"): posterior(prior, counts, alpha_map),
        }
        for name, model in models.items():
            want = score_report(np.asarray(model), GRID, *evaluation[:3])
            assert c.scores[name]["L"][t] == pytest.approx(want.likelihood, rel=1e-4), (name, n)
            assert c.scores[name]["brier"][t] == pytest.approx(want.brier, rel=1e-4), (name, n)
            assert c.scores[name]["log"][t] == pytest.approx(want.log_score, rel=1e-4), (name, n)
            assert c.n_zero[name][t] == want.n_zero
    assert c.scores[UNIFORM]["log"] == pytest.approx(np.log(1 / 8))
    assert c.n_eval == evaluation[0].size and c.n_eval_people == 15 and c.n_pool_people == 15


def test_curve_shapes_and_alpha_rules(curves, scene):
    c, _, _ = curves
    names = {UNIFORM, FF, FF_ONE, FF_EB, bff_name("p", "eb"), bff_name("p", "heldout"), bff_name("p", 5.0)}
    names.add(bff_name("p", "map"))
    assert bff_name("p", "map") == "BFF(p) (α map)"
    assert c.alphas[bff_name("p", "map")] == pytest.approx(np.full(4, scene[2].mean()))
    assert set(c.scores) == names
    for name in names:
        for score in ("L", "log", "brier"):
            assert c.scores[name][score].shape == (4,) and c.scores[name][score].dtype == np.float64
    assert np.all(c.alphas[bff_name("p", 5.0)] == 5.0)
    assert c.alphas[bff_name("p", "heldout")][0] == 5.0  # no people: the default
    assert c.scores[FF]["log"][-1] == -np.inf and c.n_zero[FF][-1] > 0
    assert c.to_dict()["scores"][FF]["log"][-1] == "-inf"


def test_catch_up_is_the_first_n_at_which_the_baseline_draws_level(curves):
    c, _, _ = curves
    c.scores["a"] = {"log": np.array([-2.0, -1.9, -1.5, -1.2]), "brier": np.array([0.9, 0.8, 0.7, 0.6])}
    c.scores["b"] = {"log": np.array([-2.1, -2.0, -1.5, -1.1]), "brier": np.array([0.95, 0.85, 0.65, 0.7])}
    assert c.catch_up("a", "b") == 4  # level at people[2] = 4
    assert c.catch_up("a", "b", "brier") == 4  # a lower loss counts as better
    assert c.catch_up("b", "a") == 0
    c.scores["b"]["log"][:] = -3.0
    assert c.catch_up("a", "b") is None


def test_bad_inputs_name_the_argument(curves, scene):
    _, pool, evaluation = curves
    with pytest.raises(InputError, match="people"):
        heldout_curves(GRID, pool, evaluation, [0, 99])
    with pytest.raises(InputError, match="alphas"):
        heldout_curves(GRID, pool, evaluation, [0], alphas=("magic",))
    with pytest.raises(InputError, match="evaluation"):
        heldout_curves(GRID, pool, tuple(v[:0] for v in evaluation))
    with pytest.raises(InputError, match="how"):
        split_people(pool[3], pool[4], "rows")
    with pytest.raises(InputError, match="person_id"):
        split_people(pool[3][:1], pool[4][:1])


def test_refusals_of_what_would_be_silently_wrong(curves, scene):
    _, pool, evaluation = curves
    with pytest.raises(InputError, match="alphas: 1e\\+38 is too large"):
        heldout_curves(GRID, pool, evaluation, [0, 1], alphas=(1e38,))
    with pytest.raises(InputError, match="alphas"):
        heldout_curves(GRID, pool, evaluation, [0, 1], alphas=(True,))
    with pytest.raises(InputError, match="pool people too"):
        heldout_curves(GRID, pool, (*evaluation[:3], pool[3][: evaluation[0].size]), [0, 1])
    with pytest.raises(InputError, match="person_id has shape"):
        heldout_curves(GRID, pool, (*evaluation[:3], evaluation[3][:2]), [0, 1])
    off = (pool[0] + 100.0, *pool[1:])
    with pytest.raises(InputError, match="pool: none of its"):
        heldout_curves(GRID, off, evaluation)
    with pytest.raises(InputError, match="people: must be whole numbers"):
        heldout_curves(GRID, pool, evaluation, [0.0, 1.5])
    with pytest.raises(InputError, match="sigma"):
        heldout_curves(GRID, pool, evaluation, [0, 1], sigma=0)
    prior, alpha_map = scene[1], scene[2]
    for bad, match in (
        ({"q": alpha_map}, r"concentrations\['q'\]: no prior of that name"),
        ({"p": alpha_map[:2]}, r"concentrations\['p'\]: shape \(2, 5\) does not fit"),
        ({"p": -alpha_map}, r"concentrations\['p'\]: must be >= 0"),
        ({"p": np.where(alpha_map > 5, np.nan, alpha_map)}, r"concentrations\['p'\]: must be finite"),
        ([alpha_map], "concentrations: a mapping"),
    ):
        with pytest.raises(InputError, match=match):
            heldout_curves(GRID, pool, evaluation, [0, 1], {"p": prior}, (5.0,), concentrations=bad)
    with pytest.raises(InputError, match="seed"):
        split_people(pool[3], pool[4], "random", seed=-1)
    lists = tuple(v.tolist() for v in evaluation[:3])
    assert heldout_curves(GRID, pool, lists, [0, 1], alphas=(5.0,)).n_eval == evaluation[0].size
    assert heldout_curves(GRID, pool, evaluation, [0, 1], alphas=(5.0,)).to_dict()["upper"]["log"] != "nan"


def test_the_curves_name_an_unknown_model_score_or_index(curves):
    held = curves[0]
    for call, message in (
        (lambda: held.summary("nope"), "model: one of .*, got 'nope'"),
        (lambda: held.percent("uniform", 99), "index: a whole number below the 4 pool sizes, got 99"),
        (lambda: held.percent("uniform", 0, "mse"), "score: one of L, log, brier, got 'mse'"),
        (lambda: held.catch_up("uniform", "nope"), "model: one of"),
    ):
        with pytest.raises(ValueError, match=message):
            call()
