"""The curves as a careful NumPy user would write them: the baseline the jitted library is timed against.

Cells and bins vectorised, prefix counts by one `bincount` over checkpoint
segments, evaluation counts by one more, then an einsum per model. The
held-out form adds the log score and Brier loss of the same models.
"""

from __future__ import annotations

import numpy as np

from bff_jax.grid import Grid


def flat_index(grid: Grid, x, y, angles, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(flat cell-and-bin index, inside) of each observation."""
    ox, oy = grid.origin
    col = np.floor((np.asarray(x) - ox) / grid.resolution).astype(np.int64)
    row = np.floor((np.asarray(y) - oy) / grid.resolution).astype(np.int64)
    inside = (row >= 0) & (row < grid.shape[0]) & (col >= 0) & (col < grid.shape[1])
    width = 2 * np.pi / k
    b = np.floor((np.mod(angles, 2 * np.pi) + width / 2) / width).astype(np.int64) % k
    return (row * grid.shape[1] + col) * k + b, inside


def counts(grid: Grid, x, y, angles, k: int) -> np.ndarray:
    flat, inside = flat_index(grid, x, y, angles, k)
    return np.bincount(flat[inside], minlength=grid.n_cells * k).reshape(*grid.shape, k)


def prefix_counts(grid: Grid, x, y, angles, sizes, k: int) -> np.ndarray:
    """(T, rows, cols, k) counts of the first n_t observations, by one bincount over segments."""
    flat, inside = flat_index(grid, x, y, angles, k)
    segment = np.searchsorted(sizes, np.arange(flat.size), side="right")
    size = grid.n_cells * k
    per = np.bincount(segment[inside] * size + flat[inside], minlength=(len(sizes) + 1) * size)
    return np.cumsum(per.reshape(len(sizes) + 1, *grid.shape, k)[: len(sizes)], axis=0)


def likelihood_curves(grid: Grid, fit, evaluation, sizes, priors: dict, alpha: float, k: int = 8) -> dict:
    """name -> (T,) L on the evaluation set of FF and BFF(uniform and each prior) from the first n_t of `fit`."""
    (ex, ey, ea), (fx, fy, fa) = evaluation, fit
    e = counts(grid, ex, ey, ea, k).astype(np.float64)
    n_eval = len(ex)
    n_out = n_eval - e.sum()
    q = prefix_counts(grid, fx, fy, fa, sizes, k).astype(np.float64)
    n = q.sum(-1, keepdims=True)
    ff = np.divide(q, n, out=np.zeros_like(q), where=n > 0)
    no_model = np.einsum("trc,rc->t", (n[..., 0] == 0).astype(np.float64), e.sum(-1))
    out = {"FF": (np.einsum("trck,rck->t", ff, e) + (n_out + no_model) / k) / n_eval}
    for name, prior in {"uniform": np.full(k, 1.0 / k), **priors}.items():
        d = (q + alpha * np.asarray(prior)) / (n + alpha)
        out[name] = (np.einsum("trck,rck->t", d, e) + n_out / k) / n_eval
    return out


def heldout_scores(grid: Grid, pool, evaluation, sizes, priors: dict, alpha: float, k: int = 8) -> dict:
    """name -> {"L", "log", "brier"} (T,) of FF, the smoothed FF (alpha 1) and BFF(each prior, `alpha`),
    built from the first n_t pool observations (pool already ordered person after person)."""
    (ex, ey, ea), (px, py, pa) = evaluation, pool
    e = counts(grid, ex, ey, ea, k).astype(np.float64)
    n_eval = len(ex)
    n_out = n_eval - e.sum()
    e_cell = e.sum(-1)
    q = prefix_counts(grid, px, py, pa, sizes, k).astype(np.float64)
    n = q.sum(-1, keepdims=True)
    models = {"FF": np.divide(q, n, out=np.zeros_like(q), where=n > 0)}
    models["FF smoothed"] = (q + 1.0 / k) / (n + 1.0)
    for name, prior in priors.items():
        models[name] = (q + alpha * np.asarray(prior)) / (n + alpha)
    out = {}
    for name, d in models.items():
        has = d.sum(-1) > 0
        missing = n_out + np.einsum("trc,rc->t", (~has).astype(np.float64), e_cell)
        with np.errstate(divide="ignore"):
            log_d = np.where(d > 0, np.log(np.where(d > 0, d, 1.0)), -np.inf)
        log = np.einsum("trck,rck->t", np.where(e > 0, log_d, 0.0), e)
        square = np.einsum("trc,rc->t", np.sum(d * d, -1), e_cell) - 2 * np.einsum("trck,rck->t", d, e)
        modelled = np.einsum("trc,rc->t", has.astype(np.float64), e_cell)
        out[name] = {
            "L": (np.einsum("trck,rck->t", d, e) + missing / k) / n_eval,
            "log": (log + missing * np.log(1.0 / k)) / n_eval,
            "brier": (square + modelled + missing * (1 - 1.0 / k)) / n_eval,
        }
    return out
