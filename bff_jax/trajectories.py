"""Per-person steps between consecutive observations: motion angles, speeds, sampling intervals."""

from __future__ import annotations

import numpy as np

from bff_jax._checks import check_real, person_ids, real_array, scalar
from bff_jax.errors import InputError


def person_steps(person_id, time, *ties) -> tuple[np.ndarray, np.ndarray]:
    """The observations sorted by person, then time (then by `ties`, e.g. x and y, so that rows of one person at
    one time do not keep the file's order), and which neighbours are one person's.

    Args:
      person_id, time: (n,) arrays; ties: (n,) arrays, the last the first tie-break.

    Returns:
      order (n,) indices sorting the observations, and same (n - 1,) bool:
      sorted observations i and i + 1 belong to one person.
    """
    person_id, time = _ids_and_times(person_id, time)
    order = np.lexsort((*ties, time, person_id))
    pid = person_id[order]
    return order, pid[1:] == pid[:-1]


def _ids_and_times(person_id, time) -> tuple[np.ndarray, np.ndarray]:
    """(n,) ids (real numbers) and float64 times, or InputError naming them."""
    check_real(person_id, "person_id")
    person_id, time = np.asarray(person_id), real_array(time, "time", finite=False)
    if person_id.ndim != 1 or person_id.shape != time.shape:
        raise InputError(f"person_id, time: must be 1-D of equal length, got {person_id.shape} and {time.shape}")
    return person_id, time


def to_observations(step, order: np.ndarray, same: np.ndarray) -> np.ndarray:
    """Each observation's value of the step to its person's next observation.

    A person's last observation takes the step before it; a person seen once
    gets NaN.

    Args:
      step: (n - 1,) values of the steps between sorted observations i and
        i + 1 (ignored where `same` is False).
      order, same: from `person_steps`.

    Returns:
      (n,) float64, aligned with the unsorted inputs.
    """
    step, order, same = np.asarray(step, np.float64), np.asarray(order), np.asarray(same)
    if step.ndim != 1 or same.shape != step.shape or order.shape != (step.size + 1,) or same.dtype != bool:
        raise InputError(
            f"to_observations: step and same (n - 1,), same bool, order (n,) (person_steps'), got {step.shape}, "
            f"{same.shape} {same.dtype} and {order.shape}"
        )
    step = np.where(same, step, np.nan)
    forward = np.append(step, np.nan)
    backward = np.insert(step, 0, np.nan)
    last = np.append(~same, True)
    out = np.empty(order.size)
    out[order] = np.where(last, backward, forward)
    return out


def _checked(person_id, time, x, y, name: str):
    ids = np.asarray(person_id)
    if not (np.issubdtype(ids.dtype, np.integer) or np.issubdtype(ids.dtype, np.floating)) or ids.dtype == bool:
        raise InputError(f"{name}: person_id must be numbers (one id per person), got {ids.dtype}")
    if np.issubdtype(ids.dtype, np.floating) and not np.isfinite(ids).all():
        raise InputError(f"{name}: person_id holds {int((~np.isfinite(ids)).sum())} NaN or infinite ids")
    arrays = [ids] + [real_array(v, f"{name}: {n}", finite=False) for n, v in zip(("time", "x", "y"), (time, x, y))]
    n = arrays[2].shape[0] if arrays[2].ndim == 1 else -1
    if any(a.shape != (n,) for a in arrays):
        raise InputError(
            f"{name}: person_id, time, x, y must be 1-D of equal length, got shapes {[a.shape for a in arrays]}"
        )
    return arrays


def motion_angles_from_positions(person_id, time, x, y) -> np.ndarray:
    """Motion angle of each observation from consecutive positions of its person.

    For each person in time order the angle points to the next position
    (the last observation uses the step from the previous one); rows of one
    time are taken in order of place. A person seen once, a step of zero
    length, or a step to or from a NaN or infinite time gives NaN.

    Args:
      person_id, time, x, y: (n,) arrays; x, y in metres.

    Returns:
      (n,) float64 radians, aligned with the inputs.
    """
    person_id, time, x, y = _checked(person_id, time, x, y, "motion_angles_from_positions")
    order, same = person_steps(person_id, time, y, x)
    with np.errstate(over="ignore", invalid="ignore"):  # steps past float64 (1e308 m) have no direction: NaN
        dx, dy, dt = np.diff(x[order]), np.diff(y[order]), np.diff(time[order])
    moved = ((dx != 0) | (dy != 0)) & np.isfinite(dx) & np.isfinite(dy) & np.isfinite(dt)  # no time: unplaced
    return to_observations(np.where(moved, np.arctan2(dy, dx), np.nan), order, same)


def speeds_from_positions(person_id, time, x, y) -> np.ndarray:
    """Speed (m/s) of each observation to its person's next one (the last uses the step before); (n,) float64.

    A step between two observations at the same time, or to or from a NaN or infinite time, has no speed: NaN.
    """
    person_id, time, x, y = _checked(person_id, time, x, y, "speeds_from_positions")
    order, same = person_steps(person_id, time, y, x)
    with np.errstate(over="ignore", invalid="ignore"):  # a step too large or too quick for float64: inf
        dt = np.diff(time[order])
        distance = np.hypot(np.diff(x[order]), np.diff(y[order]))
        speed = np.divide(distance, dt, out=np.full(dt.shape, np.nan), where=(dt > 0) & np.isfinite(dt))
    return to_observations(speed, order, same)


def median_interval(person_id, time) -> float:
    """The median positive time between a person's consecutive observations (1.0 if there is none)."""
    order, same = person_steps(person_id, time)
    time = np.asarray(time, np.float64)
    steps = np.diff(time[order])[same]
    steps = steps[steps > 0]
    return float(np.median(steps)) if steps.size else 1.0


def people_seen(person_id, sizes) -> np.ndarray:
    """How many distinct people the first n observations hold, for each n of `sizes`.

    Args:
      person_id: (N,) ids in the order observations are taken.
      sizes: (T,) numbers of observations, each in 0..N.

    Returns:
      (T,) int64.
    """
    person_id = person_ids(person_id)
    try:
        sizes = np.asarray(sizes)
        if sizes.size == 0:  # no size asked: no count (an empty list reads as float64)
            sizes = sizes.astype(np.int64)
    except (TypeError, ValueError):
        sizes = np.asarray(None)
    if sizes.ndim != 1 or sizes.dtype == bool or not np.issubdtype(sizes.dtype, np.integer):
        raise InputError(f"sizes: a 1-D array of whole numbers of observations, got {sizes.dtype} {sizes.shape}")
    if sizes.size and (sizes.min() < 0 or sizes.max() > person_id.size):
        raise InputError(f"sizes: must lie in 0..{person_id.size}, got {sizes.min()}..{sizes.max()}")
    first = np.zeros(person_id.size + 1, np.int64)
    _, index = np.unique(person_id, return_index=True)
    first[index + 1] = 1
    return np.cumsum(first)[sizes]


def by_person_order(person_id, time) -> np.ndarray:
    """Indices putting observations person after person, in order of first appearance, each in time order (stable).

    "First appearance" is the first row of a person in the given order.
    """
    person_id, time = _ids_and_times(person_id, time)
    _, first, inverse = np.unique(person_id, return_index=True, return_inverse=True)
    return np.lexsort((time, first[inverse.ravel()]))


def trajectory_ends(person_id) -> np.ndarray:
    """(P,) int64: for observations already person after person, the number of observations up to each person's end."""
    check_real(person_id, "person_id")
    person_id = np.asarray(person_id)
    if person_id.ndim != 1:
        raise InputError(f"person_id: must be 1-D, got shape {person_id.shape}")
    if person_id.size == 0:
        return np.zeros(0, np.int64)
    change = np.flatnonzero(person_id[1:] != person_id[:-1]) + 1
    return np.append(change, person_id.size).astype(np.int64)


def resample_mask(person_id, time, rate_hz: float) -> np.ndarray:
    """(n,) bool: the rows that keep each person's track at about `rate_hz` observations per second.

    A person's rows fall in bins of 1 / rate_hz seconds from their first
    row (shifted a quarter bin, so that tracks already at the rate, with
    jitter, keep every row); the first row of each bin is kept. A track
    at a lower rate keeps all its rows.
    """
    rate_hz = scalar(rate_hz, "rate_hz", lambda v: 0 < v < 1e9, "must be a positive number of observations per second")
    person_id, time = person_ids(person_id), real_array(time, "time", finite=False)
    if person_id.shape != time.shape or person_id.ndim != 1:
        raise InputError(f"person_id, time: must be 1-D of equal length, got {person_id.shape} and {time.shape}")
    if not np.all(np.isfinite(time)):
        raise InputError(f"time: {int((~np.isfinite(time)).sum())} times are not finite")
    order, same = person_steps(person_id, time)
    t = time[order]
    start = np.maximum.accumulate(np.where(np.insert(~same, 0, True), np.arange(t.size), 0)) if t.size else order
    bins = np.floor((t - t[start]) * rate_hz + 0.25)
    new = np.insert(~same | (bins[1:] != bins[:-1]), 0, True)[: t.size]
    keep = np.zeros(t.size, bool)
    keep[order] = new
    return keep
