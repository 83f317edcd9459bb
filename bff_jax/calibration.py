"""Tempering a prior toward uniform, by a weight fitted on buildings it was not trained on.

A network's prior on a building it never saw can be sure and wrong; its
mixture with the uniform distribution,

    tempered = (1 - w) * prior + w / k,

keeps every direction at probability w / k or more, so one surprising
observation costs at most log(k / w) nats. `fit_temper` picks w on held-out
buildings (in `experiments.transfer_real`, the leave-one-out folds other
than the one scored), maximising the mean over buildings of the log score
at n = 0. A network folder's `calibration.json` holds its weight;
`prior_map_from_checkpoint` (so `bff prior` and every experiment) applies it.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from bff_jax._files import atomic_path
from bff_jax.errors import FormatError, InputError
from bff_jax.scores import scores_from_counts

TEMPER_GRID = np.linspace(0.0, 1.0, 101)
CALIBRATION_FILE = "calibration.json"


def check_weight(weight) -> float:
    """The weight as a float in [0, 1]; InputError otherwise."""
    if isinstance(weight, bool) or not isinstance(weight, (int, float, np.floating)) or not 0.0 <= weight <= 1.0:
        raise InputError(f"weight: the uniform share must be a number in [0, 1], got {weight!r}")
    return float(weight)


def temper(prior, weight: float):
    """(..., k) the prior mixed with uniform: (1 - weight) * prior + weight / k, in the prior's dtype.

    Args:
      prior: (rows, cols, k) (or any (..., k)) probabilities.
      weight: the uniform share, 0 (the prior) to 1 (uniform).
    """
    weight = check_weight(weight)
    prior = jnp.asarray(prior)
    if prior.ndim < 1 or prior.shape[-1] < 1 or not jnp.issubdtype(prior.dtype, jnp.floating):
        raise InputError(f"prior: must be (..., k) floating probabilities, got {prior.dtype} {prior.shape}")
    return ((1.0 - weight) * prior + weight / prior.shape[-1]).astype(prior.dtype)


def temper_scores(prior, eval_counts, n_observations: int, grid: Sequence[float] = TEMPER_GRID) -> np.ndarray:
    """(len(grid),) log score (nats/obs) at n = 0 of the prior tempered by each weight of `grid`.

    Args:
      prior: (rows, cols, k) the prior on the evaluation grid.
      eval_counts: (rows, cols, k) the evaluation observations per cell and direction.
      n_observations: all evaluation observations, those off the grid included (scored as uniform).
    """
    return np.array([scores_from_counts(temper(prior, w), eval_counts, n_observations).log_score for w in grid])


def fit_temper(scores: Sequence[np.ndarray], grid: Sequence[float] = TEMPER_GRID) -> float:
    """The weight of `grid` with the highest mean over buildings of their `temper_scores` rows.

    Args:
      scores: one (len(grid),) row per building (each building counts once, whatever its size).
    """
    rows = np.asarray(scores, np.float64)
    grid = np.asarray(grid, np.float64)
    if rows.ndim != 2 or rows.shape[0] == 0 or rows.shape[1] != grid.size:
        raise InputError(f"scores: need one row of {grid.size} scores per building, got shape {rows.shape}")
    mean = np.mean(rows, axis=0)
    if not np.isfinite(mean).any():
        raise InputError("scores: no weight of the grid gives a finite mean log score")
    return float(grid[int(np.nanargmax(np.where(np.isfinite(mean), mean, -np.inf)))])


def _network_folder(folder: str | Path) -> Path:
    """A network's folder (priors/<m/px>/) from it or its checkpoints/ folder."""
    folder = Path(folder)
    return folder.parent if folder.name == "checkpoints" else folder


def write_calibration(folder: str | Path, weight: float, fitted: dict) -> Path:
    """Write `folder`/calibration.json: the uniform share `weight` and how it was `fitted` (atomic)."""
    record = {"temper": check_weight(weight), "fitted": fitted}
    path = _network_folder(folder) / CALIBRATION_FILE
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(record, indent=1) + "\n")
    return path


def read_calibration(folder: str | Path) -> dict:
    """The network folder's calibration record ({"temper": weight, "fitted": ...}); {} where it has none."""
    path = _network_folder(folder) / CALIBRATION_FILE
    if not path.is_file():
        return {}
    try:
        record = json.loads(path.read_text())
        check_weight(record["temper"])
    except (ValueError, KeyError, TypeError) as err:
        raise FormatError(f"{path}: not a calibration record with a temper weight in [0, 1] ({err})") from None
    return record
