"""Proper scores of a map of dynamics on observed motions: log predictive probability and Brier loss, beside L.

The paper's L = mean d[cell, bin] is linear in the model: its expectation
under the true direction distribution p is highest for all mass on p's
largest bin, so it rewards a map for being sure. The mean log predictive
probability (nats per observation, higher is better) and the Brier loss
(mean squared distance of d to the observed one-hot direction, lower is
better) are proper: both are best, in expectation, at d = p.

All three come from the evaluation counts E[cell, bin] in one jitted pass,
with the observations off the grid and in cells without a model handled by
the same `missing` policy as `bff_jax.likelihood`: "uniform" scores them as
d = 1/k, "skip" leaves them out, "zero" as d = 0 (log score minus infinity,
Brier loss 1).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from bff_jax._checks import check_counts, check_model, check_points, check_real, is_traced, whole
from bff_jax._files import json_safe
from bff_jax.defaults import MISSING_POLICIES, Missing
from bff_jax.errors import InputError
from bff_jax.floor_field import transition_counts
from bff_jax.grid import Grid, check_grid

SCORES = ("L", "log", "brier")
# What each score is, for tables and axes: higher is better for L and log, lower for the Brier loss.
LABELS = {
    "L": "L (paper's metric, higher is better)",
    "log": "log score, nats/obs (higher is better)",
    "brier": "Brier loss (lower is better)",
}


@dataclasses.dataclass(frozen=True)
class ScoreReport:
    """The three scores of one model on one set of observations, with the bookkeeping behind them.

    Attributes:
      likelihood: the paper's L, mean d[cell, bin]. With missing="skip" and
        nothing modelled, each score is NaN (as for `LikelihoodReport`).
      log_score: mean log d[cell, bin] in nats per observation; minus
        infinity when `n_zero` > 0 (or missing="zero" meets a missing one).
      brier: mean sum_i (d_i - [i = bin])^2, a loss in [0, 2].
      n_observations: all observations given.
      n_outside: of them, off the grid.
      n_no_model: of them, in a cell whose model row sums to 0.
      n_zero: of them, in a modelled cell whose model gives their bin probability 0.
      missing: the policy applied to outside and no-model observations.
    """

    likelihood: float
    log_score: float
    brier: float
    n_observations: int
    n_outside: int
    n_no_model: int
    n_zero: int
    missing: Missing

    def to_dict(self) -> dict:
        """The fields, with a non-finite score as the string "-inf" or "nan" (strict JSON has neither)."""
        return json_safe(dataclasses.asdict(self))


def score_sums(model, eval_counts):
    """(5,) sums over the modelled cells: L numerator, log numerator (positive-probability observations only),
    Brier numerator, no-model observations, zero-probability observations. Traceable; vmap it over models.

    Args:
      model: (rows, cols, k) float; eval_counts: (rows, cols, k) counts.
    """
    d = jnp.asarray(model)
    d = d.astype(jnp.promote_types(d.dtype, jnp.float32))  # float16 sums overflow at 65,504 observations
    e = jnp.asarray(eval_counts).astype(d.dtype)
    has_model = d.sum(-1, keepdims=True) > 0
    e_model = jnp.where(has_model, e, 0)
    zero = (e_model > 0) & (d <= 0)
    log_d = jnp.log(jnp.where(d > 0, d, 1))
    n_cell = e_model.sum(-1)
    return jnp.stack(
        [
            jnp.sum(e_model * d),
            jnp.sum(jnp.where(zero, 0, e_model * log_d)),
            jnp.sum(n_cell * jnp.sum(jnp.where(has_model, d * d, 0), -1)) - 2 * jnp.sum(e_model * d) + n_cell.sum(),
            jnp.sum(jnp.where(has_model, 0, e)),
            jnp.sum(jnp.where(zero, e_model, 0)),
        ]
    )


_score_sums = jax.jit(score_sums)


def combine(sums, n_outside, n_total: int, missing: Missing, k: int) -> dict[str, np.ndarray]:
    """Per-observation scores from `score_sums` (..., 5), with `n_outside` (...) off-grid observations.

    Returns {"L", "log", "brier", "n_no_model", "n_zero"}, each of shape (...) (float64; counts int64).
    """
    check_missing(missing)
    s = np.asarray(sums, np.float64)
    n_no_model = np.rint(s[..., 3]).astype(np.int64)
    n_zero = np.rint(s[..., 4]).astype(np.int64)
    n_missing = n_no_model + np.asarray(n_outside, np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        if missing == "skip":
            n = (n_total - n_missing).astype(np.float64)
            n = np.where(n > 0, n, np.nan)
            likelihood, log, brier = s[..., 0] / n, s[..., 1] / n, s[..., 2] / n
        else:
            d = 1.0 / k if missing == "uniform" else 0.0
            log_missing = np.log(d) * n_missing if missing == "uniform" else np.where(n_missing > 0, -np.inf, 0.0)
            likelihood = (s[..., 0] + d * n_missing) / n_total
            log = (s[..., 1] + log_missing) / n_total
            brier = (s[..., 2] + (1 - 2 * d + k * d * d) * n_missing) / n_total
    log = np.where(n_zero > 0, -np.inf, log)
    return {"L": likelihood, "log": log, "brier": brier, "n_no_model": n_no_model, "n_zero": n_zero}


def check_missing(missing: str) -> None:
    """InputError unless `missing` is one of MISSING_POLICIES."""
    if missing not in MISSING_POLICIES:
        raise InputError(f"missing: must be one of {', '.join(MISSING_POLICIES)}, got {missing!r}")


def _float_model(model, shape=None):
    if not is_traced(model):
        check_real(model, "model")
    model = jnp.asarray(model)
    if model.ndim != 3 or (shape is not None and model.shape[:2] != tuple(shape)):
        want = (*shape, "k") if shape is not None else "(rows, cols, k)"
        raise InputError(f"model: expected shape {want}, got {model.shape}")
    if not jnp.issubdtype(model.dtype, jnp.floating):
        model = model.astype(jnp.result_type(float))
    check_model(model)
    return model


def scores_from_counts(model, eval_counts, n_observations: int, missing: Missing = "uniform") -> ScoreReport:
    """L, log score and Brier loss of `model` on observations with counts `eval_counts`.

    Args:
      model: (rows, cols, k) transition probabilities; a row summing to 0 is "no model".
      eval_counts: (rows, cols, k) counts of the observations on the grid.
      n_observations: all observations, those off the grid included (>= eval_counts' total).
      missing: "uniform", "skip" or "zero", for off-grid and no-model observations.
    """
    check_missing(missing)
    check_counts(eval_counts, "eval_counts")
    if np.ndim(eval_counts) != 3:
        raise InputError(f"eval_counts: expected (rows, cols, k), got shape {np.shape(eval_counts)}")
    model = _float_model(model, np.shape(eval_counts)[:2])
    if np.shape(eval_counts) != model.shape:
        raise InputError(f"eval_counts: expected shape {model.shape} (the model's), got {np.shape(eval_counts)}")
    counts = np.asarray(eval_counts)
    if not np.all(np.mod(counts, 1) == 0):
        raise InputError("eval_counts: must be whole numbers of observations")
    on_grid = int(counts.sum())
    if not whole(n_observations, None, 2**62):
        raise InputError(f"n_observations: must be an int of at most 2^62, got {n_observations!r:.60}")
    if n_observations < 1:
        raise InputError(f"n_observations: {n_observations}; there is nothing to score")
    if n_observations < on_grid:
        raise InputError(f"n_observations: {n_observations} is fewer than the {on_grid} counted on the grid")
    sums = jax.device_get(_score_sums(model, jnp.asarray(eval_counts)))
    n_outside = n_observations - on_grid
    values = combine(sums, n_outside, n_observations, missing, model.shape[-1])
    return ScoreReport(
        float(values["L"]),
        float(values["log"]),
        float(values["brier"]),
        int(n_observations),
        int(n_outside),
        int(values["n_no_model"]),
        int(values["n_zero"]),
        missing,
    )


def score_report(model, grid: Grid, x, y, angles, missing: Missing = "uniform") -> ScoreReport:
    """L, log score and Brier loss of `model` (on `grid`) on the observations (x, y, angles).

    Args:
      model: (rows, cols, k) transition probabilities on `grid`.
      grid: the model's cells.
      x, y: (n,) metres; angles: (n,) radians.
      missing: "uniform" (default), "skip" or "zero", for off-grid and no-model observations.
    """
    check_grid(grid)
    model = _float_model(model, grid.shape)
    check_points(x, y, angles)
    n = int(np.size(x))
    if n == 0:
        raise InputError("the dataset has no observations")
    e = np.asarray(transition_counts(grid, x, y, angles, model.shape[-1]))
    return scores_from_counts(model, e, n, missing)


def log_score(model, grid: Grid, x, y, angles, missing: Missing = "uniform") -> float:
    """Mean log predictive probability, nats per observation (minus infinity if one has probability 0)."""
    return score_report(model, grid, x, y, angles, missing).log_score


def brier_score(model, grid: Grid, x, y, angles, missing: Missing = "uniform") -> float:
    """Mean Brier loss (lower is better)."""
    return score_report(model, grid, x, y, angles, missing).brier
