"""Tempering a prior toward uniform, and blending it with a companion network's, by weights fitted elsewhere.

A network's prior on a building it never saw can be sure and wrong; its
mixture with the uniform distribution,

    tempered = (1 - w) * prior + w / k,

keeps every direction at probability w / k or more, so one surprising
observation costs at most log(k / w) nats. A blend adds a second network's
prior q (e.g. one trained on other buildings):

    blended = (1 - c - w) * prior + c * q + w / k.

The weights are picked on held-out buildings (in
`experiments.transfer_real`, the leave-one-out folds other than the one
scored): those of a grid that maximise the mean over buildings of the log
score at n = 0 (`fit_temper`, `fit_blend`), or, with objective "worst", the
lowest building's score (weights that guard the building the prior knows
least, at a cost to the others). A network folder's
`calibration.json` holds them; `prior_map_from_checkpoint` (so `bff prior`
and every experiment) applies them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from bff_jax import pretrained
from bff_jax._checks import check_prior, check_real, is_traced, real_array, scalar
from bff_jax._files import as_path, atomic_path, read_json
from bff_jax.errors import FormatError, InputError
from bff_jax.scores import scores_from_counts

TEMPER_GRID = np.linspace(0.0, 1.0, 101)
# (companion share c, uniform share w) in steps of 0.05 with c + w <= 1.
BLEND_GRID = np.array([(c, w) for c in range(21) for w in range(21 - c)], np.float64) / 20
CALIBRATION_FILE = "calibration.json"
OBJECTIVES = ("mean", "worst")  # what a fit maximises over buildings: their mean score, or their lowest


def check_weight(weight, name: str = "weight") -> float:
    """The weight as a float in [0, 1]; InputError naming it otherwise."""
    return scalar(weight, name, lambda v: 0 <= v <= 1, "the share must be a number in [0, 1]")


def _probabilities(prior, name: str):
    if not is_traced(prior):
        check_real(prior, name)
        kind = np.asarray(prior).dtype
        if not np.issubdtype(kind, np.floating):
            raise InputError(f"{name}: must be (..., k) floating probabilities, got {kind}")
        check_prior(prior, name)
    prior = jnp.asarray(prior)
    if prior.ndim < 1 or prior.shape[-1] < 1 or not jnp.issubdtype(prior.dtype, jnp.floating):
        raise InputError(f"{name}: must be (..., k) floating probabilities, got {prior.dtype} {prior.shape}")
    return prior


def blend(prior, companion=None, share: float = 0.0, uniform: float = 0.0):
    """(..., k) (1 - share - uniform) * prior + share * companion + uniform / k, in the prior's dtype.

    Args:
      prior: (rows, cols, k) (or any (..., k)) probabilities.
      companion: probabilities of the prior's shape, or None when `share` is 0.
      share: the companion's share; uniform: the uniform distribution's; each in [0, 1], together at most 1.
    """
    share, uniform = check_weight(share, "share"), check_weight(uniform, "uniform")
    if share + uniform > 1.0 + 1e-9:
        raise InputError(f"share, uniform: together at most 1, got {share} + {uniform}")
    prior = _probabilities(prior, "prior")
    out = (1.0 - share - uniform) * prior + uniform / prior.shape[-1]
    if share > 0:
        if companion is None:
            raise InputError("companion: needed for a share above 0")
        companion = _probabilities(companion, "companion")
        if companion.shape != prior.shape:
            raise InputError(f"companion: must have the prior's shape {prior.shape}, got {companion.shape}")
        out = out + share * companion
    return out.astype(prior.dtype)


def temper(prior, weight: float):
    """(..., k) the prior mixed with uniform: (1 - weight) * prior + weight / k (`blend` without a companion)."""
    return blend(prior, uniform=check_weight(weight))


def temper_scores(
    prior, eval_counts, n_observations: int, grid: Sequence[float] | np.ndarray = TEMPER_GRID
) -> np.ndarray:
    """(len(grid),) log score (nats/obs) at n = 0 of the prior tempered by each weight of `grid`.

    Args:
      prior: (rows, cols, k) the prior on the evaluation grid.
      eval_counts: (rows, cols, k) the evaluation observations per cell and direction.
      n_observations: all evaluation observations, those off the grid included (scored as uniform).
    """
    weights = _weights(grid, "grid")
    if weights.ndim != 1:
        raise InputError(f"grid: one uniform share per entry, got shape {weights.shape}")
    return np.array([scores_from_counts(temper(prior, w), eval_counts, n_observations).log_score for w in weights])


def blend_scores(prior, companion, eval_counts, n_observations: int, grid=BLEND_GRID) -> np.ndarray:
    """(len(grid),) log score at n = 0 of `blend(prior, companion, c, w)` for each (c, w) row of `grid`."""
    rows = _weights(grid, "grid")
    if rows.ndim != 2 or rows.shape[1] != 2:
        raise InputError(f"grid: rows of (companion share, uniform share), got shape {rows.shape}")
    return np.array(
        [scores_from_counts(blend(prior, companion, c, w), eval_counts, n_observations).log_score for c, w in rows]
    )


def _weights(grid, name: str) -> np.ndarray:
    """A grid of shares as float64, each in [0, 1]; InputError naming it otherwise."""
    values = real_array(grid, name)
    if ((values < 0) | (values > 1)).any():
        raise InputError(f"{name}: shares must lie in [0, 1], got {values.min():g} to {values.max():g}")
    return values


def _best(scores, size: int, objective: str) -> int:
    if objective not in OBJECTIVES:
        raise InputError(f"objective: one of {', '.join(OBJECTIVES)}, got {objective!r}")
    rows = real_array(scores, "scores", finite=False)  # -inf: a weight that gives some observation 0
    if size == 0:
        raise InputError("grid: no weights to choose from")
    if rows.ndim != 2 or rows.shape[0] == 0 or rows.shape[1] != size:
        raise InputError(f"scores: need one row of {size} scores per building, got shape {rows.shape}")
    value = np.mean(rows, axis=0) if objective == "mean" else np.min(rows, axis=0)
    if not np.isfinite(value).any():
        raise InputError(f"scores: no weight of the grid gives a finite {objective} log score")
    return int(np.argmax(np.where(np.isfinite(value), value, -np.inf)))


def fit_temper(
    scores: Sequence[np.ndarray], grid: Sequence[float] | np.ndarray = TEMPER_GRID, objective: str = "mean"
) -> float:
    """The weight of `grid` with the highest mean (or, objective "worst", lowest) over buildings of their
    `temper_scores` rows.

    Args:
      scores: one (len(grid),) row per building (each building counts once, whatever its size).
    """
    values = _weights(grid, "grid")
    if values.ndim != 1:
        raise InputError(f"grid: one uniform share per entry, got shape {values.shape}")
    return float(values[_best(scores, values.size, objective)])


def fit_blend(scores: Sequence[np.ndarray], grid=BLEND_GRID, objective: str = "mean") -> tuple[float, float]:
    """(companion share, uniform share) of `grid` with the highest mean (or, objective "worst", lowest) over
    buildings of their `blend_scores`."""
    grid = _weights(grid, "grid")
    if grid.ndim != 2 or grid.shape[1] != 2:
        raise InputError(f"grid: rows of (companion share, uniform share), got shape {grid.shape}")
    if (grid.sum(1) > 1 + 1e-9).any():
        raise InputError("grid: a row's companion and uniform shares add up to more than 1")
    c, w = grid[_best(scores, grid.shape[0], objective)]
    return float(c), float(w)


def _network_folder(folder: str | Path) -> Path:
    """A network's folder (priors/<m/px>/) from it or its checkpoints/ folder."""
    folder = Path(folder)
    return folder.parent if folder.name == "checkpoints" else folder


def write_calibration(folder: str | Path, weight: float, fitted: dict, companion: dict | None = None) -> Path:
    """Write `folder`/calibration.json (atomic): the uniform share `weight`, how it was `fitted`, and a
    companion {"network": pretrained:NAME or a folder relative to this one, "resolution": m/px, "share": c}."""
    record: dict = {"temper": check_weight(weight), "fitted": fitted}
    if companion is not None:
        if not isinstance(companion, dict):
            raise InputError(f"companion: a dict with network, resolution and share, got {type(companion).__name__}")
        record["blend"] = _checked_companion(companion, "companion")
        if record["temper"] + record["blend"]["share"] > 1.0 + 1e-9:
            raise InputError("companion: its share and the uniform share add up to more than 1")
    try:  # before any folder is made
        text = json.dumps(record, indent=1, allow_nan=False) + "\n"
    except (TypeError, ValueError) as err:
        raise InputError(f"fitted: must be strict JSON (numbers, text, lists, dicts): {err}") from None
    path = _network_folder(as_path(folder, "folder")) / CALIBRATION_FILE
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path


def _checked_companion(companion: dict, where: str) -> dict:
    network, resolution = companion.get("network"), companion.get("resolution")
    if not isinstance(network, str) or not network:
        raise InputError(f"{where}: 'network' must name a network (pretrained:NAME or a folder)")
    if (
        not isinstance(resolution, (int, float))
        or isinstance(resolution, bool)
        or not math.isfinite(resolution)
        or resolution <= 0
    ):
        raise InputError(f"{where}: 'resolution' must be the companion's input resolution in m/px")
    share = check_weight(companion.get("share"), f"{where} share")
    return {"network": network, "resolution": float(resolution), "share": share}


def read_calibration(folder: str | Path) -> dict:
    """The network folder's calibration record ({"temper": weight, "fitted": ..., "blend"?}); {} where none."""
    path = _network_folder(as_path(folder, "folder")) / CALIBRATION_FILE
    if path.is_dir():
        raise InputError(f"{path}: is a folder, not a calibration record")
    if not path.is_file():
        return {}
    record = read_json(path, "a calibration record")
    try:
        check_weight(record["temper"])
        if "blend" in record:
            record["blend"] = _checked_companion(record["blend"], "blend")
            if record["temper"] + record["blend"]["share"] > 1.0 + 1e-9:
                raise InputError("the blend's share and the uniform share add up to more than 1")
    except (ValueError, KeyError, TypeError, AttributeError) as err:
        raise FormatError(f"{path}: not a calibration record with a temper weight in [0, 1] ({err})") from None
    return record


def companion_folder(folder: str | Path, blend_record: dict) -> Path:
    """The checkpoint folder of a calibration's companion: a shipped set's network, or a folder (relative to
    the calibrated network's folder when not absolute)."""
    network = blend_record["network"]
    if network.startswith(pretrained.PREFIX):
        return pretrained.load(network).checkpoint(blend_record["resolution"])
    path = Path(network)
    return path if path.is_absolute() else _network_folder(folder) / path
