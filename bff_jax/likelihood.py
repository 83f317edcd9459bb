"""The paper's metric: average likelihood of observed motions, and its curves."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np

from bff_jax._checks import (
    check_alpha,
    check_counts,
    check_k,
    check_points,
    check_prior,
    check_sizes,
    check_sizes_within,
    is_traced,
    scalar,
    whole,
)
from bff_jax.alpha import empirical_bayes_alpha
from bff_jax.defaults import MISSING_POLICIES as MISSING_POLICIES
from bff_jax.defaults import Missing as Missing
from bff_jax.effective_counts import cumulative_people_per_cell
from bff_jax.errors import InputError
from bff_jax.floor_field import count_outside, cumulative_counts, floor_field, transition_counts
from bff_jax.grid import Grid, check_grid
from bff_jax.posterior import dirichlet_posterior_mean, uniform_prior
from bff_jax.scores import check_missing, score_report

# A concentration >= 0; "fit" for empirical Bayes on the counts at every n; "fit-people" for empirical Bayes on the
# effective counts (each person once per cell, `bff_jax.effective_counts`), whose posterior weighs the data by people.
Alpha = float | Literal["fit", "fit-people"]
FITTED_ALPHAS = ("fit", "fit-people")
FF = "FF"
UNIFORM = "BFF(uniform)"


def _combine(numerator: float, n_missing: int, n_total: int, missing: str, k: int) -> float:
    """Average over observations, given the sum over modelled ones."""
    if missing == "skip":
        n = n_total - n_missing
        return float(numerator) / n if n > 0 else float("nan")
    value = 1.0 / k if missing == "uniform" else 0.0
    return (float(numerator) + value * n_missing) / n_total


@dataclasses.dataclass(frozen=True)
class LikelihoodReport:
    """Average likelihood with the bookkeeping behind it.

    Attributes:
      value: L(D | d), NaN with missing="skip" when nothing was modelled.
      n_observations: all observations given.
      n_outside: of them, outside the grid.
      n_no_model: of them, inside the grid in a cell whose model row sums to 0.
      missing: the policy applied to outside and no-model observations.
    """

    value: float
    n_observations: int
    n_outside: int
    n_no_model: int
    missing: Missing


def likelihood_report(model, grid: Grid, x, y, angles, missing: Missing = "uniform") -> LikelihoodReport:
    """L(D | d) = (1/N) sum_j d[c_j, bin_j], computed as sum_{c,i} E[c,i] d[c,i] / N (by `scores.score_report`,
    which computes the proper scores in the same pass).

    Args:
      model: (rows, cols, k) transition probabilities on `grid`; a row
        summing to 0 means "no model" for that cell.
      grid: the model's cells.
      x, y: (n,) metres; angles: (n,) radians of the observations D.
      missing: observations outside the grid or in a cell without a model
        count as 1/k ("uniform"), are left out ("skip"), or count 0 ("zero").
    """
    report = score_report(model, grid, x, y, angles, missing)
    return LikelihoodReport(report.likelihood, report.n_observations, report.n_outside, report.n_no_model, missing)


def average_likelihood(model, grid: Grid, x, y, angles, missing: Missing = "uniform") -> float:
    """The average likelihood L(D | d) as a float; see `likelihood_report`."""
    return likelihood_report(model, grid, x, y, angles, missing).value


@dataclasses.dataclass(frozen=True)
class Curves:
    """Average likelihood of each model as a function of observations used.

    Attributes:
      n: (T,) numbers of observations the models were built from.
      values: model name -> (T,) float64 L on the evaluation set. Names:
        "FF", "BFF(uniform)" and "BFF(<prior name>)".
      upper_bound: L of the floor field of the evaluation set on itself.
      alpha: the concentration used.
      missing: the policy for observations without a model.
      n_eval: evaluation observations; n_eval_outside of them outside the grid.
      n_fit: observations available for building models; n_fit_outside of
        them outside the grid (never counted).
      alphas: BFF model name -> (T,) concentration used at each n.
    """

    n: np.ndarray
    values: dict[str, np.ndarray]
    upper_bound: float
    alpha: float | str
    missing: Missing
    n_eval: int
    n_eval_outside: int
    n_fit: int
    n_fit_outside: int
    alphas: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)

    def table(self, index: int = 0) -> dict[str, dict[str, float]]:
        """Table I row at n[index]: model -> {"L": ..., "percent": ...}.

        percent = 100 (L - L_uniform) / (L_upper - L_uniform), with L_uniform
        the BFF(uniform) value at the same n.
        """
        if not whole(index, -self.n.size, self.n.size - 1):
            raise InputError(f"index: a whole number below the {self.n.size} sample sizes, got {index!r:.40}")
        base = float(self.values[UNIFORM][index])
        return {
            name: {"L": float(v[index]), "percent": percent_of_range(float(v[index]), base, self.upper_bound)}
            for name, v in self.values.items()
        } | {"upper bound": {"L": self.upper_bound, "percent": 100.0}}

    def to_dict(self) -> dict:
        return {
            "n": self.n.tolist(),
            "L": {name: v.tolist() for name, v in self.values.items()},
            "upper_bound": self.upper_bound,
            "alpha": self.alpha,
            "missing": self.missing,
            "n_eval": self.n_eval,
            "n_eval_outside": self.n_eval_outside,
            "n_fit": self.n_fit,
            "n_fit_outside": self.n_fit_outside,
            "alphas": {name: v.tolist() for name, v in self.alphas.items()},
        }


def percent_of_range(value: float, uniform: float, upper: float) -> float:
    """Table I's "%": 100 (L - L_uniform) / (L_upper - L_uniform); NaN where L_upper is L_uniform (no range to
    measure in: the evaluation's own floor field is uniform)."""
    value, uniform, upper = (
        scalar(v, n, finite=False) for v, n in ((value, "value"), (uniform, "uniform"), (upper, "upper"))
    )
    span = upper - uniform
    return 100.0 * (value - uniform) / span if span != 0 else float("nan")


@jax.jit
def _curve_sums(cum_counts, eval_counts, priors, alphas):
    """Numerators and no-model counts for FF and each prior at each sample size.

    cum_counts (T, R, C, k), eval_counts (R, C, k), priors (M, R, C, k),
    alphas (M, T). Returns bff (M, T), ff (T,), ff_no_model (T,), upper numerator ().
    """
    e = eval_counts.astype(priors.dtype)
    q = cum_counts.astype(priors.dtype)

    def bff_sum(prior, counts, alpha):
        return jnp.sum(e * dirichlet_posterior_mean(prior, counts, alpha))

    bff = jax.vmap(lambda p, a: jax.vmap(lambda c, at: bff_sum(p, c, at))(q, a))(priors, alphas)
    n_cell = q.sum(axis=-1)
    ff = jax.vmap(lambda c: jnp.sum(e * floor_field(c)))(q)
    e_cell = eval_counts.sum(axis=-1)
    ff_no_model = jnp.sum(jnp.where(n_cell > 0, 0, e_cell[None]), axis=(1, 2))
    upper = jnp.sum(e * floor_field(e))
    return bff, ff, ff_no_model, upper


MAX_SIZES = 1_000_000  # sample sizes of one curve at most (each is a (rows, cols, k) count array)


def sample_sizes(
    n_observations: int, every: int = 2000, stop: int | None = None, include_all: bool = False
) -> np.ndarray:
    """Sample sizes n = 0, every, 2 every, ... up to min(stop, n_observations), inclusive.

    With include_all, n_observations itself is added as the last size when
    it is within `stop` (so the curve ends at the whole dataset).
    """
    for name, value in (("n_observations", n_observations), ("every", every), ("stop", stop)):
        if (value is not None or name != "stop") and (not whole(value, 0, 2**62)):
            raise InputError(f"{name}: must be a whole number of observations from 0 to 2^62, got {value!r:.60}")
    n_observations, every = int(n_observations), int(every)  # Python ints: an int8 `every` would overflow
    stop = None if stop is None else int(stop)
    if every < 1:
        raise InputError(f"every: must be a positive number of observations, got {every}")
    last = n_observations if stop is None else min(stop, n_observations)
    if last // every >= MAX_SIZES:
        raise InputError(f"every: {every} makes {last // every + 1:,} sample sizes, more than {MAX_SIZES:,}")
    n = np.arange(0, last + 1, every, dtype=np.int64)
    if include_all and last == n_observations and n[-1] != n_observations:
        n = np.append(n, n_observations)
    return n


def likelihood_curves(
    grid: Grid,
    fit: tuple,
    evaluation: tuple,
    sizes,
    priors: Mapping[str, object] | None = None,
    alpha: Alpha = 5.0,
    missing: Missing = "uniform",
    k: int = 8,
    fit_person_id=None,
) -> Curves:
    """The paper's curves: models from the first n observations of `fit`, scored on `evaluation`.

    For every sample size n: FF(fit[:n]), BFF(uniform, fit[:n]) and
    BFF(prior, fit[:n]) for each named prior, all evaluated on the whole
    evaluation set, in one jitted computation over counts (cost
    O(T * cells * k) after one pass over the data). With fit = evaluation this
    is the paper's protocol; the upper bound is FF(evaluation) on itself.

    Args:
      grid: cells of the models.
      fit, evaluation: (x, y, angles) tuples of (n,) arrays (metres, radians).
      sizes: (T,) non-decreasing numbers of observations n, e.g. `sample_sizes(N)`.
      priors: name -> (rows, cols, k) or (k,) prior.
      alpha: Dirichlet concentration (>= 0), or "fit" for the empirical-Bayes
        alpha of each prior at each n (`bff_jax.alpha.fit_alpha` on
        the first n observations), reported in `Curves.alphas`; or
        "fit-people": the same on effective counts, each person once per
        cell, with the posterior (q_eff + alpha prior) / (P + alpha) (P the
        people seen in the cell; needs `fit_person_id`).
      missing: policy for observations with no model ("uniform", "skip", "zero").
      k: direction bins.
      fit_person_id: (n,) person ids of `fit` (for alpha="fit-people").
    """
    k = check_k(k)
    alpha = _check_curve_alpha(alpha)
    check_grid(grid)
    for name, value in (("fit", fit), ("evaluation", evaluation)):
        if not isinstance(value, (tuple, list)) or len(value) != 3:
            raise InputError(f"{name}: an (x, y, angles) tuple of (n,) arrays, got {_kind(value)}")
    fx, fy, fa = check_points(*fit)
    ex, ey, ea = check_points(*evaluation)
    sizes = np.asarray(sizes)
    check_sizes_within(sizes, np.size(fx))
    cum_people = None
    if alpha == "fit-people":
        if fit_person_id is None or np.shape(fit_person_id) != np.shape(fx):
            raise InputError(
                f'alpha="fit-people" needs fit_person_id of shape {np.shape(fx)}, one id per fit observation'
            )
        cum_people = cumulative_people_per_cell(grid, fit_person_id, fx, fy, sizes)
    return curves_from_counts(
        cumulative_counts(grid, fx, fy, fa, sizes, k),
        transition_counts(grid, ex, ey, ea, k),
        sizes,
        grid,
        int(np.size(ex)),
        int(np.size(fx)),
        count_outside(grid, fx, fy),
        priors,
        alpha,
        missing,
        cum_people,
    )


def _check_curve_alpha(alpha):
    """alpha as a float, or one of FITTED_ALPHAS; InputError otherwise (one alpha for every curve)."""
    if isinstance(alpha, str):
        if alpha not in FITTED_ALPHAS:
            raise InputError(f"alpha: a number >= 0 or one of {', '.join(FITTED_ALPHAS)}, got {alpha!r:.60}")
        return alpha
    if np.ndim(alpha) != 0:
        raise InputError(f"alpha: one number >= 0 for every curve, got shape {np.shape(alpha)}")
    check_alpha(alpha)
    return float(alpha)


def _kind(value) -> str:
    return f"a {len(value)}-tuple" if isinstance(value, (tuple, list)) else f"a {type(value).__name__}"


def _effective(q, cum_people, dtype):
    """Counts weighed by people: the floor field q / N is unchanged and a cell counts its P people, q P / N."""
    if cum_people is None or np.shape(cum_people) != q.shape[:-1]:
        raise InputError(f'alpha="fit-people": cum_people must have shape {q.shape[:-1]}, got {np.shape(cum_people)}')
    if not is_traced(cum_people, q):
        check_counts(np.asarray(cum_people)[..., None], "cum_people")
        people, n_obs = np.asarray(cum_people, np.float64), np.asarray(q, np.float64).sum(-1)
        if (people != np.round(people)).any() or (people > n_obs).any() or ((people == 0) & (n_obs > 0)).any():
            raise InputError(
                "cum_people: whole numbers of people, from 1 to N in every cell with N > 0 observations, 0 elsewhere"
            )
    n = q.sum(-1, keepdims=True).astype(dtype)
    return q.astype(dtype) * jnp.where(n > 0, jnp.asarray(cum_people, dtype)[..., None] / jnp.maximum(n, 1), 0.0)


def _stacked_priors(priors, grid: Grid, k: int, dtype) -> tuple[list[str], jax.Array]:
    """(curve names, (models, rows, cols, k) priors): the uniform prior first, then each named prior."""
    if priors is not None and not isinstance(priors, Mapping):
        raise InputError(f"priors: a mapping name -> prior, got {type(priors).__name__}")
    rows = [uniform_prior(k, grid.shape)]
    names = [UNIFORM]
    for name, prior in (priors or {}).items():
        check_prior(prior, name=f"priors[{name!r}]")
        prior = jnp.asarray(prior, dtype)
        if prior.shape[-1] != k:
            raise InputError(f"priors[{name!r}]: has k={prior.shape[-1]} bins, expected {k}")
        try:
            rows.append(jnp.broadcast_to(prior, (*grid.shape, k)))
        except ValueError:
            raise InputError(
                f"priors[{name!r}]: shape {prior.shape} does not fit the grid {(*grid.shape, k)}"
            ) from None
        if f"BFF({name})" == UNIFORM:
            raise InputError(f"priors[{name!r}]: the name of the built-in uniform curve, {UNIFORM}; name it otherwise")
        names.append(f"BFF({name})")
    return names, jnp.stack(rows)


def _alphas(alpha: Alpha, q, stacked, dtype):
    """(models, T) concentrations: alpha itself, or fitted by empirical Bayes per prior and n."""
    if alpha not in FITTED_ALPHAS:
        return jnp.full((stacked.shape[0], q.shape[0]), float(alpha), dtype)
    # Empirical Bayes on the first n observations, per prior and n (n = 0 gives the prior anyway), over the
    # cells the fit ever reaches: a cell without counts adds exactly 0 to the marginal likelihood.
    seen = np.asarray(q.sum(-1).max(0) > 0)
    q_seen, p_seen = q[:, seen].astype(dtype), stacked[:, seen]
    return jax.vmap(lambda p: jax.vmap(lambda c: empirical_bayes_alpha(p, c))(q_seen))(p_seen)


def curves_from_counts(
    cum_counts,
    eval_counts,
    sizes,
    grid: Grid,
    n_eval: int,
    n_fit: int,
    n_fit_outside: int,
    priors: Mapping[str, object] | None = None,
    alpha: Alpha = 5.0,
    missing: Missing = "uniform",
    cum_people=None,
) -> Curves:
    """`likelihood_curves` from counts already made (e.g. streamed from a file).

    Args:
      cum_counts: (T, rows, cols, k) counts of the first n_t fit observations.
      eval_counts: (rows, cols, k) counts of the evaluation set.
      sizes: (T,) the n_t.
      n_eval: evaluation observations, those off the grid included.
      n_fit, n_fit_outside: fit observations, and those off the grid.
      cum_people: (T, rows, cols) people seen per cell among the first n_t
        (`effective_counts.cumulative_people_per_cell`); alpha="fit-people" needs it.
    """
    check_missing(missing)
    alpha = _check_curve_alpha(alpha)
    check_grid(grid)
    sizes = check_sizes(sizes)
    check_counts(eval_counts, "eval_counts")
    check_counts(cum_counts, "cum_counts")
    e = jnp.asarray(eval_counts)
    if e.ndim != 3 or e.shape[:2] != grid.shape:
        raise InputError(f"eval_counts: expected shape ({grid.shape[0]}, {grid.shape[1]}, k), got {e.shape}")
    if np.shape(cum_counts) != (sizes.size, *e.shape):
        raise InputError(
            f"cum_counts: expected shape {(sizes.size, *e.shape)} (one per size), got {np.shape(cum_counts)}"
        )
    on_grid = int(e.sum())
    for name, value, least in (
        ("n_eval", n_eval, max(on_grid, 1)),
        ("n_fit", n_fit, 0),
        ("n_fit_outside", n_fit_outside, 0),
    ):
        if not whole(value, least, 2**62):
            raise InputError(f"{name}: must be a whole number of observations >= {least}, got {value!r:.60}")
    if n_fit_outside > n_fit:
        raise InputError(f"n_fit_outside: {n_fit_outside} is more than the {n_fit} fit observations")
    q = jnp.asarray(cum_counts)
    k = e.shape[-1]
    dtype = jnp.result_type(float)
    if alpha == "fit-people":
        q = _effective(q, cum_people, dtype)
    names, stacked = _stacked_priors(priors, grid, k, dtype)
    n_eval_outside = n_eval - int(e.sum())
    alphas = _alphas(alpha, q, stacked, dtype)
    bff, ff, ff_no_model, upper = jax.device_get(_curve_sums(q, e, stacked, alphas))
    values = {FF: np.array([_combine(v, n_eval_outside + m, n_eval, missing, k) for v, m in zip(ff, ff_no_model)])}
    values |= {
        name: np.array([_combine(v, n_eval_outside, n_eval, missing, k) for v in row]) for name, row in zip(names, bff)
    }
    return Curves(
        n=np.asarray(sizes).astype(np.int64),
        values=values,
        upper_bound=_combine(upper, n_eval_outside, n_eval, missing, k),
        alpha=alpha if alpha in FITTED_ALPHAS else float(alpha),
        missing=missing,
        n_eval=n_eval,
        n_eval_outside=n_eval_outside,
        n_fit=n_fit,
        n_fit_outside=n_fit_outside,
        alphas={name: np.asarray(row, np.float64) for name, row in zip(names, jax.device_get(alphas))},
    )
