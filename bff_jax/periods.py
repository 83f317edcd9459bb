"""Time-of-day maps: counts with a time axis, and a BFF per period whose prior is the all-day map.

The hierarchy: period map theta_t ~ Dir(alpha_t * m_t), all-day map
m ~ Dir(alpha * learned prior). Each period's all-day map m_t is the
posterior mean of the all-day level from every observation except the
period's own (or from counts given for it), so no observation is counted
twice; with a single period the all-day map is the learned prior and the
period's map is the flat BFF.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from bff_jax._checks import (
    check_alpha,
    check_counts,
    check_k,
    check_points,
    check_prior,
    is_traced,
    real_array,
    scalar,
    whole,
)
from bff_jax._system import check_memory
from bff_jax.alpha import fit_alpha
from bff_jax.defaults import DAY_S as DAY_S
from bff_jax.defaults import HOUR_S as HOUR_S
from bff_jax.errors import InputError
from bff_jax.floor_field import _flat_index
from bff_jax.grid import Grid, cell_floor, check_grid
from bff_jax.posterior import dirichlet_posterior_mean

MAX_PERIODS = 86_400  # periods of a cycle at most: one a second of a day


def _positive(value, name: str) -> float:
    return scalar(value, name, lambda v: v > 0, "expected a positive number of seconds")


def n_periods(period_s: float = HOUR_S, cycle_s: float = DAY_S) -> int:
    """Periods in a cycle (24 hours in a day); ValueError unless the period divides the cycle."""
    period_s, cycle_s = _positive(period_s, "period_s"), _positive(cycle_s, "cycle_s")
    t = cycle_s / period_s
    if not t < 2**31:
        raise InputError(f"period_s: {period_s:g} s makes {t:.3g} periods of the cycle, more than 2^31")
    if abs(t - round(t)) > 1e-9 * t or round(t) < 1:
        raise InputError(f"period_s: {period_s:g} s does not divide the cycle of {cycle_s:g} s into whole periods")
    return int(round(t))


def period_index(time, period_s: float = HOUR_S, utc_offset_s: float = 0.0, cycle_s: float = DAY_S) -> np.ndarray:
    """(n,) int32 period of each time: floor(((time + utc_offset_s) mod cycle_s) / period_s), a time on a
    period's edge to rounding in the period it starts (0.6 s in 0.2 s periods is period 3, as `Grid` puts a
    point on an edge in the cell above).

    Args:
      time: (n,) seconds (e.g. Unix seconds in UTC, or seconds from the start of a run).
      period_s: length of a period (3600: the hour of the day).
      utc_offset_s: added to the times first (ATC: 9 h, Japan's time).
      cycle_s: the cycle the periods repeat in (a day).
    """
    t = n_periods(period_s, cycle_s)
    utc_offset_s = scalar(utc_offset_s, "utc_offset_s", lambda v: abs(v) <= cycle_s, "seconds within one cycle")
    time = real_array(time, "time", finite=False)
    if not np.isfinite(time).all():
        raise InputError(f"time: {int(np.count_nonzero(~np.isfinite(time)))} times are not finite")
    # floor(t / p) mod n is floor((t mod cycle) / p) (p divides the cycle); the edge's rounding is that of t,
    # so Unix seconds (1.35e9: steps of 2e-7 s) and seconds of the day find the same edges.
    index = cell_floor(time + float(utc_offset_s), 0.0, float(period_s))
    return np.mod(index, t).astype(np.int32)


@functools.partial(jax.jit, static_argnames=("grid", "n_periods", "k"))
def _period_counts(grid: Grid, cells, angles, periods, n_periods: int, k: int):
    flat, inside = _flat_index(grid, cells, angles, k)
    size = grid.n_cells * k
    target = jnp.asarray(periods).ravel() * size + flat
    counts = jnp.zeros(n_periods * size, jnp.int32).at[target].add(inside.astype(jnp.int32))
    return counts.reshape(n_periods, *grid.shape, k)


def period_counts(grid: Grid, x, y, angles, periods, n_periods: int, k: int = 8):
    """Counts per period, cell and direction bin.

    Args:
      grid: the cells.
      x, y: (n,) metres; angles: (n,) radians.
      periods: (n,) int period of each observation in [0, n_periods) (`period_index`).
      n_periods: T.
      k: direction bins.

    Returns:
      (T, rows, cols, k) int32; observations off the grid are not counted.
    """
    check_grid(grid)
    k = check_k(k)
    x, y, angles = check_points(x, y, angles)
    if not whole(n_periods, 1, MAX_PERIODS):
        raise InputError(f"n_periods: expected a whole number from 1 to {MAX_PERIODS:,}, got {n_periods!r:.60}")
    check_memory(4.0 * n_periods * grid.n_cells * k, f"period_counts: {n_periods:,} periods x {grid.n_cells:,} cells")
    periods = np.asarray(periods)
    if periods.shape != np.shape(x) or not np.issubdtype(periods.dtype, np.integer):
        raise InputError(
            f"periods: expected {np.shape(x)} whole numbers, one per observation, got {periods.dtype} {periods.shape}"
        )
    if periods.size and (periods.min() < 0 or periods.max() >= n_periods):
        raise InputError(f"periods: must lie in 0..{n_periods - 1}, got {periods.min()}..{periods.max()}")
    return _period_counts(grid, grid.cell_index(x, y), angles, periods.astype(np.int32), int(n_periods), k)


def all_day_maps(prior, counts, alpha, base_counts=None):
    """The all-day map each period's BFF takes as its prior: (T, ..., k).

    m_t = (C_t + alpha prior) / (N_t + alpha), where C_t holds `base_counts`
    plus the counts of every period but t (with base_counts given and T = 1,
    just base_counts). Traceable.

    Args:
      prior: (..., k) the learned prior.
      counts: (T, ..., k) counts per period.
      alpha: the all-day concentration, scalar or (...).
      base_counts: (..., k) further all-day counts (e.g. other days), or None.
    """
    if not is_traced(prior, counts, alpha, base_counts):
        _check_all_day(prior, counts, alpha, base_counts)
    counts = jnp.asarray(counts, jnp.float32)  # summed over periods: int32 would wrap where float32 rounds
    others = counts.sum(0, keepdims=True) - counts
    if base_counts is not None:
        others = others + jnp.asarray(base_counts, jnp.float32)[None]
    return jax.vmap(lambda c: dirichlet_posterior_mean(prior, c, alpha))(others)


def hierarchical_posterior(prior, counts, alpha, alpha_t, base_counts=None):
    """The period maps' posterior means (q_t + alpha_t m_t) / (n_t + alpha_t), m_t from `all_day_maps`.

    Args:
      prior: (..., k) the learned prior.
      counts: (T, ..., k) counts per period.
      alpha: the all-day concentration.
      alpha_t: (T,) or scalar, the periods' concentrations.
      base_counts: as in `all_day_maps`.

    Returns:
      (T, ..., k) expected transitions per period. Traceable; with T = 1 and
      no base counts it is `posterior(prior, counts[0], alpha_t)`.
    """
    if not is_traced(prior, counts, alpha, alpha_t, base_counts):
        _check_hierarchy(prior, counts, alpha, alpha_t, base_counts)
    return _hierarchical(prior, counts, alpha, alpha_t, base_counts)


@jax.jit
def _hierarchical(prior, counts, alpha, alpha_t, base_counts):
    counts = jnp.asarray(counts)
    m = all_day_maps(prior, counts, alpha, base_counts)
    alpha_t = jnp.broadcast_to(jnp.asarray(alpha_t, m.dtype), counts.shape[:1])
    return jax.vmap(dirichlet_posterior_mean)(m, counts, alpha_t)


def _check_hierarchy(prior, counts, alpha, alpha_t, base_counts) -> None:
    _check_all_day(prior, counts, alpha, base_counts)
    counts_shape = np.shape(counts)
    check_alpha(alpha_t, "alpha_t")
    if np.shape(alpha_t) not in ((), counts_shape[:1]):
        raise InputError(f"alpha_t: expected a number or ({counts_shape[0]},) one per period, got {np.shape(alpha_t)}")


def _check_all_day(prior, counts, alpha, base_counts) -> None:
    check_prior(prior)
    check_counts(counts)
    check_alpha(alpha)
    counts_shape, prior_shape = np.shape(counts), np.shape(prior)
    if len(counts_shape) < 2 or counts_shape[-1] != prior_shape[-1]:
        raise InputError(f"counts: expected (T, ..., {prior_shape[-1]}) like the prior, got {counts_shape}")
    try:
        cells = np.broadcast_shapes(prior_shape, counts_shape[1:])
    except ValueError:
        raise InputError(f"prior {prior_shape} and counts {counts_shape}: the cells do not broadcast") from None
    try:
        fits = np.broadcast_shapes(cells[:-1], np.shape(alpha)) == cells[:-1]
    except ValueError:
        fits = False
    if not fits:
        raise InputError(f"alpha: shape {np.shape(alpha)} does not fit the cells {cells[:-1]}")
    if base_counts is not None:
        check_counts(base_counts, "base_counts")
        if np.shape(base_counts) != counts_shape[1:]:
            raise InputError(f"base_counts: expected shape {counts_shape[1:]}, got {np.shape(base_counts)}")


def fit_period_alphas(all_day, counts, default: float = float("nan")) -> np.ndarray:
    """(T,) alpha_t by empirical Bayes: the concentration of Dir(alpha_t m_t) that best explains period t's counts.

    Args:
      all_day: (T, ..., k) the periods' all-day maps (`all_day_maps`).
      counts: (T, ..., k) counts per period.
      default: alpha_t of a period without observations (nothing to fit).
    """
    default = scalar(default, "default", lambda v: np.isnan(v) or v >= 0, "an alpha >= 0, or NaN", finite=False)
    all_day, counts = np.asarray(all_day), np.asarray(counts)
    if all_day.shape != counts.shape:
        raise InputError(f"all_day and counts must have one shape (T, ..., k), got {all_day.shape} and {counts.shape}")
    return np.array([fit_alpha(m, q) if q.sum() > 0 else default for m, q in zip(all_day, counts)])
