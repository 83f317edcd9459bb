"""Held-out curves: maps built from the first n people of a pool, scored on other people with proper scores.

The paper's protocol counts the first n observations and scores them again,
which rewards a floor field for memorising them. Here people (never rows or
track pieces) are split into a pool and an evaluation set; the models built
from the first n pool people (in order of first appearance) are scored on
every evaluation observation with L, the log score and the Brier loss
(`bff_jax.scores`), all models and sizes in one jitted pass over counts.

Models on every curve:
  uniform                 1/k everywhere
  FF                      the raw floor field (log score -inf as soon as one
                          evaluation observation meets a bin it never saw)
  FF smoothed (α=1)       uniform prior, alpha = 1
  FF smoothed (EB)        uniform prior and the first empirical-Bayes rule
                          asked for ("eb" if none; with "eb-people" its
                          posterior is on effective counts too): BFF
                          without a learned prior
  BFF(<prior>) (<alpha>)  each prior, for each alpha rule asked for
  BFF(<prior>) (α map)    each prior given a concentration map (a network's
                          concentration head), with that alpha in each cell
Alpha rules (`ALPHA_RULES`): "eb" (empirical Bayes on the counts with the weak
prior of `bff_jax.alpha.fit_alpha`), "eb-flat" (without it), "eb-people"
(empirical Bayes and posterior on effective counts, each person once per
cell: `bff_jax.effective_counts`), "heldout" (the alpha, on the log grid,
with the best log score of one half of the n pool people given the other
half, both ways: an inner split of the pool, never the evaluation people),
or a number (fixed).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from bff_jax._checks import check_alpha, check_k, check_points, check_prior, check_real, person_ids, whole
from bff_jax._files import json_safe
from bff_jax.alpha import ALPHA_SIGMA, LOG_ALPHA_GRID, check_sigma, empirical_bayes_alpha_entries, heldout_log_scores
from bff_jax.defaults import ALPHA_RULES as ALPHA_RULES
from bff_jax.defaults import DEFAULT_ALPHA, Missing
from bff_jax.defaults import SPLITS as SPLITS
from bff_jax.effective_counts import cumulative_people_per_cell
from bff_jax.errors import InputError
from bff_jax.floor_field import cumulative_counts, floor_field, transition_counts
from bff_jax.grid import Grid
from bff_jax.posterior import dirichlet_posterior_mean, uniform_prior
from bff_jax.scores import SCORES, combine, score_sums

DEFAULT_RULES: tuple[str | float, ...] = (DEFAULT_ALPHA, "eb-people", "heldout")
UNIFORM, FF, FF_ONE, FF_EB = "uniform", "FF", "FF smoothed (α=1)", "FF smoothed (EB)"
UPPER = "own floor field"  # the evaluation people's floor field scored on themselves
MAP_RULE = "map"  # a curve's alpha rule where each cell has its own, from a concentration map
_RULE_LABELS = {
    "eb": "EB",
    "eb-flat": "EB, flat",
    "eb-people": "EB, people",
    "heldout": "held-out α",
    MAP_RULE: "α map",
}


def rule_label(rule: str | float) -> str:
    """How a curve's name shows its alpha rule: "EB, people", "held-out α", "α=5"."""
    return _RULE_LABELS[rule] if isinstance(rule, str) else f"α={float(rule):g}"


def bff_name(prior: str, rule: str | float) -> str:
    return f"BFF({prior}) ({rule_label(rule)})"


def first_appearance_order(person_id, time) -> np.ndarray:
    """The distinct people, ordered by the time each is first seen (ties by id)."""
    person_id, time = _ids_and_times(person_id, time)
    ids, inverse = np.unique(person_id, return_inverse=True)
    first = np.full(ids.size, np.inf)
    np.minimum.at(first, inverse.ravel(), time)
    return ids[np.lexsort((ids, first))]


def _ids_and_times(person_id, time) -> tuple[np.ndarray, np.ndarray]:
    person_id = np.asarray(person_id)
    check_real(time, "time")
    try:
        time = np.asarray(time, np.float64)
    except (TypeError, ValueError):
        raise InputError(f"time: must be numbers (seconds), got {np.asarray(time).dtype}") from None
    if person_id.ndim != 1 or person_id.shape != time.shape:
        raise InputError(f"person_id, time: must be 1-D of equal length, got {person_id.shape} and {time.shape}")
    if not np.issubdtype(person_id.dtype, np.integer):
        raise InputError(f"person_id: must be integers, got {person_id.dtype}")
    if not np.all(np.isfinite(time)):
        raise InputError("time: must be finite")
    return person_id, time


def split_people(person_id, time, how: str = "alternate", seed: int = 0) -> np.ndarray:
    """(n,) bool, True for observations of pool people, False for evaluation people.

    People, never rows, are split: every observation of a person goes one way.

    Args:
      person_id: (n,) int person of each observation; time: (n,) seconds.
      how: "alternate" (people in order of first appearance, alternately
        pool and evaluation, the first to the pool), "random" (each person
        half of them, drawn by `seed`, to the pool), "time" (the first half
        of the people to appear form the pool).
      seed: for "random".
    """
    if how not in SPLITS:
        raise InputError(f"how: must be one of {', '.join(SPLITS)}, got {how!r}")
    if not whole(seed, 0):
        raise InputError(f"seed: must be an int >= 0, got {seed!r}")
    order = first_appearance_order(person_id, time)
    if order.size < 2:
        raise InputError(f"person_id: a split needs at least 2 people, got {order.size}")
    if how == "alternate":
        pool = order[::2]
    elif how == "time":
        pool = order[: (order.size + 1) // 2]
    else:
        ids = np.sort(order)
        pool = ids[np.random.default_rng(seed).permutation(ids.size)[: (ids.size + 1) // 2]]
    return np.isin(np.asarray(person_id), pool)


def people_sizes(n_people: int, per_decade: Sequence[int] = (1, 2, 5)) -> np.ndarray:
    """0, 1, 2, 5, 10, 20, 50, ... below n_people, then n_people: sizes for a curve on a log axis."""
    if not whole(n_people, 0, 2**62 - 1):
        raise InputError(f"n_people: must be an int from 0 to 2^62, got {n_people!r:.60}")
    try:
        per_decade = tuple(per_decade)  # a generator is read once
    except TypeError:
        raise InputError(f"per_decade: must be whole numbers >= 1, got {per_decade!r:.60}") from None
    if not per_decade or any(not whole(m, 1) for m in per_decade):
        raise InputError(f"per_decade: must be whole numbers >= 1, got {per_decade!r}")
    sizes, scale = [0], 1
    while scale < n_people:
        sizes += [m * scale for m in per_decade if m * scale < n_people]
        scale *= 10
    return np.unique(np.array([*sizes, n_people], np.int64))


@dataclasses.dataclass(frozen=True)
class HeldoutCurves:
    """Scores of each model against the number of pool people it was built from.

    Attributes:
      people: (T,) numbers of pool people n.
      observations: (T,) their observations (on the grid or not).
      scores: model -> score ("L", "log", "brier") -> (T,) float64, on the
        evaluation people. Names: see the module docstring.
      n_zero: model -> (T,) evaluation observations it gives probability 0.
      alphas: model -> (T,) concentration used (the smoothed and BFF models).
      upper: score -> the evaluation people's own floor field scored on them.
      n_pool_people, n_eval_people, n_eval, n_eval_outside: the split's sizes
        (n_eval_people 0 when the evaluation came without person ids).
      missing: the policy for observations off the grid or without a model.
    """

    people: np.ndarray
    observations: np.ndarray
    scores: dict[str, dict[str, np.ndarray]]
    n_zero: dict[str, np.ndarray]
    alphas: dict[str, np.ndarray]
    upper: dict[str, float]
    n_pool_people: int
    n_eval_people: int
    n_eval: int
    n_eval_outside: int
    missing: Missing

    def catch_up(self, model: str, baseline: str = FF_ONE, score: str = "log") -> int | None:
        """The first n at which `baseline` scores at least as well as `model`; None: at no n of the curve."""
        self._check_model(model)
        self._check_model(baseline)
        if score not in self.upper:
            raise InputError(f"score: one of {', '.join(self.upper)}, got {score!r:.40}")
        a, b = self.scores[model][score], self.scores[baseline][score]
        level = np.flatnonzero(b <= a if score == "brier" else b >= a)
        return int(self.people[level[0]]) if level.size else None

    def _check_model(self, model) -> None:
        if not isinstance(model, str) or model not in self.scores:
            raise InputError(f"model: one of {', '.join(self.scores)}, got {model!r:.60}")

    def percent(self, model: str, index: int = 0, score: str = "log") -> float:
        """100 (s - s_uniform) / (s_upper - s_uniform) at people[index]: how far from uniform to the own floor field."""
        self._check_model(model)
        if score not in self.upper:
            raise InputError(f"score: one of {', '.join(self.upper)}, got {score!r:.40}")
        if not whole(index, -len(self.people), len(self.people) - 1):
            raise InputError(f"index: a whole number below the {len(self.people)} pool sizes, got {index!r:.40}")
        u = float(self.scores[UNIFORM][score][index])
        span = self.upper[score] - u
        return 100.0 * (float(self.scores[model][score][index]) - u) / span if span != 0 else float("nan")

    def summary(self, model: str) -> dict:
        """A model's numbers at n = 0 ("log0", its "log_percent0", "brier0", "heldout_L0") and, but for
        uniform, the people at which the smoothed floor field (alpha 1; empirical Bayes where the curves hold
        it) and, by held-out L, the raw floor field first match it."""
        self._check_model(model)
        row = {
            "log0": float(self.scores[model]["log"][0]),
            "log_percent0": self.percent(model, 0, "log"),
            "brier0": float(self.scores[model]["brier"][0]),
            "heldout_L0": float(self.scores[model]["L"][0]),
        }
        if model == UNIFORM:
            return row
        return row | {
            "ff_smoothed_catches_up": self.catch_up(model, FF_ONE),
            "ff_eb_catches_up": self.catch_up(model, FF_EB) if FF_EB in self.scores else None,
            "ff_catches_up_by_heldout_L": self.catch_up(model, FF, "L"),
        }

    def to_dict(self) -> dict:
        """The curves for strict JSON: non-finite numbers as the strings "-inf", "inf" and "nan"."""
        return json_safe(
            {
                "people": self.people.tolist(),
                "observations": self.observations.tolist(),
                "scores": {m: {s: v.tolist() for s, v in row.items()} for m, row in self.scores.items()},
                "n_zero": {m: v.tolist() for m, v in self.n_zero.items()},
                "alphas": {m: v.tolist() for m, v in self.alphas.items()},
                "upper": self.upper,
                "n_pool_people": self.n_pool_people,
                "n_eval_people": self.n_eval_people,
                "n_eval": self.n_eval,
                "n_eval_outside": self.n_eval_outside,
                "missing": self.missing,
            }
        )


@dataclasses.dataclass(frozen=True)
class _Spec:
    name: str
    prior: int  # index into the stacked priors; 0 is uniform
    rule: str | float


def _specs(
    prior_names: Sequence[str], rules: Sequence[str | float], fit_baseline: bool, mapped: Sequence[str] = ()
) -> list[_Spec]:
    eb = next((r for r in rules if isinstance(r, str) and r != "heldout"), "eb")
    specs = [_Spec(FF_ONE, 0, 1.0)] + ([_Spec(FF_EB, 0, eb)] if fit_baseline else [])
    rules = [r if isinstance(r, str) else float(r) for r in rules]
    specs += [_Spec(bff_name(name, rule), i + 1, rule) for i, name in enumerate(prior_names) for rule in rules]
    return specs + [
        _Spec(bff_name(name, MAP_RULE), i + 1, MAP_RULE) for i, name in enumerate(prior_names) if name in mapped
    ]


def _check_rules(rules) -> list[str | float]:
    """The alpha rules as a list, or InputError naming the bad one."""
    if isinstance(rules, (str, bytes)) or not isinstance(rules, Sequence):
        raise InputError(f"alphas: a sequence of rules ({', '.join(ALPHA_RULES)} or numbers >= 0), got {rules!r}")
    if not rules:
        raise InputError("alphas: give at least one rule")
    for rule in rules:
        if isinstance(rule, str):
            if rule not in ALPHA_RULES:
                raise InputError(f"alphas: each must be one of {', '.join(ALPHA_RULES)} or a number >= 0, got {rule!r}")
        elif isinstance(rule, bool) or not isinstance(rule, (int, float, np.integer, np.floating)):
            raise InputError(f"alphas: a fixed alpha must be a number >= 0, got {rule!r}")
        else:
            check_alpha(float(rule), "alphas")
    return list(rules)


@jax.jit
def _heldout_alpha(prior, half_a, half_b):
    """Alpha on the log grid with the best log score of each half given the other."""
    scores = heldout_log_scores(prior, half_a, half_b) + heldout_log_scores(prior, half_b, half_a)
    both = (half_a.sum() > 0) & (half_b.sum() > 0)
    return jnp.where(both, jnp.exp(LOG_ALPHA_GRID[jnp.argmax(scores)]), DEFAULT_ALPHA)


@functools.partial(jax.jit, static_argnames="rule")
def _rule_alphas(rule: str, prior, q, q_eff, half_a, entries, sigma):
    """(T,) alphas of one prior at every size by one of ALPHA_RULES; prior (cells, k) and the counts
    (T, cells, k) of the cells the pool reaches; `entries` the flat (cell, bin) indices with counts."""
    if rule == "heldout":
        return jax.lax.map(lambda ab: _heldout_alpha(prior, ab[0], ab[1]), (half_a, q - half_a))
    counts, s = (q_eff, sigma) if rule == "eb-people" else (q, jnp.inf if rule == "eb-flat" else sigma)
    p = prior.reshape(-1)[entries]

    def fit(c):
        alpha = empirical_bayes_alpha_entries(p, c.reshape(-1)[entries], c.sum(-1), s)
        return jnp.where(c.sum() > 0, alpha, DEFAULT_ALPHA)

    return jax.lax.map(fit, counts)


@functools.partial(jax.jit, static_argnames="dtype")
def _float_and_effective(q, people, dtype):
    """(counts as floats, effective counts: each cell's counts scaled to its people), both (T, rows, cols, k)."""
    qf = q.astype(dtype)
    n_cell = qf.sum(-1, keepdims=True)
    return qf, qf * jnp.where(n_cell > 0, people.astype(dtype)[..., None] / jnp.maximum(n_cell, 1), 0.0)


@jax.jit
def _all_sums(priors, use_people, alphas, q, q_eff, e):
    """Score sums (models + 1, T, 5): the raw floor field first, then each model's posterior; alphas
    (models, T, rows, cols)."""
    ff = jax.lax.map(lambda c: score_sums(floor_field(c), e), q)

    def model(args):
        prior, people, alpha = args
        counts = jnp.where(people, q_eff, q)
        return jax.vmap(lambda c, a: score_sums(dirichlet_posterior_mean(prior, c, a), e))(counts, alpha)

    return jnp.concatenate([ff[None], jax.lax.map(model, (priors, use_people, alphas))])


def _sizes(people) -> np.ndarray:
    """`people` as int64 sizes; InputError for anything but whole numbers."""
    values = np.asarray(people)
    numeric = np.issubdtype(values.dtype, np.integer) or np.issubdtype(values.dtype, np.floating)
    if values.dtype == bool or not numeric or not np.all(np.isfinite(values)) or not np.all(np.mod(values, 1) == 0):
        raise InputError(f"people: must be whole numbers of people, got {people!r}")
    return values.astype(np.int64)


def _check_evaluation_people(person_id: np.ndarray, shape: tuple, pool_people: np.ndarray) -> None:
    """InputError unless the evaluation's person ids are one per observation and none is a pool person."""
    person_id = person_ids(person_id, "evaluation: person_id")
    if person_id.shape != shape:
        raise InputError(f"evaluation: person_id has shape {person_id.shape}, the points {shape}")
    shared = np.intersect1d(person_id, pool_people)
    if shared.size:
        raise InputError(
            f"evaluation: {shared.size} of its people are pool people too (e.g. {shared[0]}); held-out scores "
            "need other people (split them with split_people)"
        )


def _alpha_maps(concentrations: Mapping[str, object] | None, names: list[str], grid: Grid, dtype) -> dict:
    """name -> (rows, cols) concentration map, checked against the priors and the grid."""
    if concentrations is None:
        return {}
    if not isinstance(concentrations, Mapping):
        raise InputError(f"concentrations: a mapping name -> alpha map, got {type(concentrations).__name__}")
    out = {}
    for name, alpha in concentrations.items():
        if name not in names:
            raise InputError(f"concentrations[{name!r}]: no prior of that name (priors: {', '.join(names) or 'none'})")
        alpha = np.asarray(alpha)
        if alpha.shape != grid.shape:
            raise InputError(f"concentrations[{name!r}]: shape {alpha.shape} does not fit the grid {grid.shape}")
        check_alpha(alpha, f"concentrations[{name!r}]")
        out[name] = jnp.asarray(alpha, dtype)
    return out


def _stack(priors: Mapping[str, object] | None, grid: Grid, k: int, dtype) -> tuple[list[str], jax.Array]:
    rows, names = [uniform_prior(k, grid.shape).astype(dtype)], []
    for name, prior in (priors or {}).items():
        check_prior(prior, name=f"priors[{name!r}]")
        prior = jnp.asarray(prior, dtype)
        if prior.shape != (*grid.shape, k) and prior.shape != (k,):
            raise InputError(f"priors[{name!r}]: shape {prior.shape} does not fit the grid {(*grid.shape, k)}")
        rows.append(jnp.broadcast_to(prior, (*grid.shape, k)))
        names.append(name)
    return names, jnp.stack(rows)


def heldout_curves(
    grid: Grid,
    pool: tuple,
    evaluation: tuple,
    people=None,
    priors: Mapping[str, object] | None = None,
    alphas: Sequence[str | float] = DEFAULT_RULES,
    missing: Missing = "uniform",
    k: int = 8,
    sigma: float = ALPHA_SIGMA,
    fit_baseline: bool = True,
    concentrations: Mapping[str, object] | None = None,
) -> HeldoutCurves:
    """Models from the first n pool people, scored on the evaluation observations, for each n of `people`.

    Args:
      grid: the models' cells.
      pool: (x, y, angles, person_id, time) of the pool people's observations (metres, radians, seconds).
      evaluation: (x, y, angles) of the evaluation people's observations, and
        optionally their person_id (counted into `n_eval_people`; else 0).
      people: (T,) non-decreasing numbers of pool people; default `people_sizes` of all of them.
      priors: name -> (rows, cols, k) or (k,) prior.
      alphas: the alpha rules of each BFF curve (`ALPHA_RULES` or fixed numbers).
      missing: "uniform", "skip" or "zero", for observations off the grid or without a model.
      k: direction bins.
      sigma: the weak prior's spread on log alpha for the "eb" rules.
      fit_baseline: include "FF smoothed (EB)"; False leaves it out, so that with fixed alphas only no
        empirical-Bayes fit runs (the fits are most of the curves' time).
      concentrations: name of a prior -> (rows, cols) alpha map (a network's concentration head): adds
        the curve "BFF(name) (α map)", whose `alphas` entry is the map's mean.
    """
    k = check_k(k)
    check_sigma(sigma)
    rules = _check_rules(alphas)
    if not isinstance(pool, (tuple, list)) or not isinstance(evaluation, (tuple, list)):
        raise InputError("pool and evaluation: tuples of arrays, (x, y, angles, person_id, time) and (x, y, angles)")
    if len(pool) != 5 or len(evaluation) not in (3, 4):
        raise InputError("pool: (x, y, angles, person_id, time); evaluation: (x, y, angles[, person_id])")
    if priors is not None and not isinstance(priors, Mapping):
        raise InputError(f"priors: a mapping name -> prior, got {type(priors).__name__}")
    px, py, pa = (np.asarray(v) for v in check_points(*pool[:3]))
    person, time = _ids_and_times(pool[3], pool[4])
    if person.shape != px.shape:
        raise InputError(f"pool: person_id has shape {person.shape}, the points {px.shape}")
    ex, ey, ea = (np.asarray(v) for v in check_points(*evaluation[:3]))
    n_eval = int(np.size(ex))
    if n_eval == 0:
        raise InputError("evaluation: no observations")
    if len(evaluation) == 4:
        _check_evaluation_people(np.asarray(evaluation[3]), ex.shape, person)
    order = first_appearance_order(person, time)
    position = np.argsort(order)
    rank = position[np.searchsorted(order[position], person)]
    sizes = people_sizes(order.size) if people is None else _sizes(people)
    if sizes.ndim != 1 or sizes.size == 0 or np.any(np.diff(sizes) < 0) or sizes[0] < 0 or sizes[-1] > order.size:
        raise InputError(f"people: must be non-decreasing numbers in 0..{order.size} (the pool's people)")
    by_person = np.lexsort((time, rank))
    px, py, pa, rank = px[by_person], py[by_person], pa[by_person], rank[by_person]
    n_obs = np.searchsorted(rank, sizes, side="left").astype(np.int64)
    q = cumulative_counts(grid, px, py, pa, n_obs, k)
    if px.size and int(np.asarray(q[-1]).sum()) == 0 and sizes[-1] == order.size:
        raise InputError(f"pool: none of its {px.size} observations lies on the grid ({grid.describe()})")
    even = rank % 2 == 0
    half_a = cumulative_counts(grid, px[even], py[even], pa[even], np.searchsorted(rank[even], sizes), k)
    p_cells = cumulative_people_per_cell(grid, rank, px, py, n_obs)
    e = transition_counts(grid, ex, ey, ea, k)
    dtype = jnp.result_type(float)
    names, stacked = _stack(priors, grid, k, dtype)
    maps = _alpha_maps(concentrations, names, grid, dtype)
    specs = _specs(names, rules, fit_baseline, list(maps))
    qf, q_eff = _float_and_effective(q, jnp.asarray(p_cells), dtype)
    # A cell the pool never reaches adds exactly 0 to every fit: fit on the cells it does reach.
    seen = np.asarray(q[-1].sum(-1) > 0)
    fit_q, fit_eff, fit_half = qf[:, seen], q_eff[:, seen], half_a.astype(dtype)[:, seen]
    # Counts only grow with n: the entries with counts at the last size hold every entry with counts.
    entries = jnp.asarray(np.flatnonzero(np.asarray(q[-1])[seen].reshape(-1) > 0))
    alpha_rows = [
        jnp.full(sizes.size, jnp.mean(maps[names[s.prior - 1]]), dtype)
        if s.rule == MAP_RULE
        else _rule_alphas(s.rule, stacked[s.prior][seen], fit_q, fit_eff, fit_half, entries, sigma)
        if isinstance(s.rule, str)
        else jnp.full(sizes.size, s.rule, dtype)
        for s in specs
    ]
    per_cell = jnp.stack(
        [
            jnp.broadcast_to(maps[names[s.prior - 1]], (sizes.size, *grid.shape))
            if s.rule == MAP_RULE
            else jnp.broadcast_to(a[:, None, None], (sizes.size, *grid.shape))
            for s, a in zip(specs, alpha_rows)
        ]
    )
    use_people = jnp.array([s.rule == "eb-people" for s in specs])
    sums = jax.device_get(_all_sums(stacked[np.array([s.prior for s in specs])], use_people, per_cell, qf, q_eff, e))
    n_outside = n_eval - int(np.asarray(e).sum())
    combined = combine(sums, n_outside, n_eval, missing, k)
    uniform = combine(jax.device_get(score_sums(stacked[0], e)), n_outside, n_eval, missing, k)
    upper = combine(jax.device_get(score_sums(floor_field(e), e)), n_outside, n_eval, missing, k)
    model_names = [FF] + [s.name for s in specs]
    scores = {UNIFORM: {s: np.full(sizes.size, float(uniform[s])) for s in SCORES}}
    scores |= {m: {s: combined[s][i] for s in SCORES} for i, m in enumerate(model_names)}
    n_zero = {UNIFORM: np.zeros(sizes.size, np.int64)} | {m: combined["n_zero"][i] for i, m in enumerate(model_names)}
    return HeldoutCurves(
        people=sizes,
        observations=n_obs,
        scores=scores,
        n_zero=n_zero,
        alphas={s.name: np.asarray(a, np.float64) for s, a in zip(specs, jax.device_get(alpha_rows))},
        upper={s: float(upper[s]) for s in SCORES},
        n_pool_people=int(order.size),
        n_eval_people=int(np.unique(np.asarray(evaluation[3])).size) if len(evaluation) == 4 else 0,
        n_eval=n_eval,
        n_eval_outside=n_outside,
        missing=missing,
    )
