"""Scoring predicted futures: the people to predict, their true positions, ADE/FDE per horizon, paired intervals.

A person is predicted once, from their first `observe` rows: the row after
them is the start (position, time t0), the observed rows give speed and
heading (`predict.current_motion`). Their true position at t0 + i dt is
interpolated linearly in time between their rows; steps past their last row
have no truth. People are kept as the published client keeps them: more
than observe + 1 rows, at least dt of track after t0, and no stretch of 10
rows over which they move less than 1 m (standing or loitering).

ADE at horizon h is the mean displacement error over steps 1 .. h / dt, FDE
the error at step h / dt, each per sample; "mean" averages the samples,
"best" takes the best of them, both over the samples still running at the
horizon (a future that ended, off the map, is left out as the published
client leaves it out). A (person, horizon) pair counts where the
truth reaches the horizon, the same pairs for every method.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from bff_jax import tables
from bff_jax._checks import person_ids, real_array, scalar, whole
from bff_jax.defaults import MAX_SPEED
from bff_jax.errors import InputError
from bff_jax.io.tracks import Tracks
from bff_jax.predict.rollout import current_motion

IDLE_ROWS, IDLE_METRES = 10, 1.0  # the published client's filter of people who stand or loiter
MAX_STEPS = 10_000_000  # steps of one prediction: past this the truth alone would not fit in memory
MAX_ERROR = 1e12  # metres of a displacement error at most (sums of them stay finite)
MAX_BOOTSTRAP = 100_000_000  # pairs x resamples of one interval (0.8 GB of float64)


@dataclasses.dataclass(frozen=True)
class Cases:
    """The people to predict and their truth.

    Attributes:
      person_id: (people,) int64.
      observed: (people, observe, 2) the observed positions, oldest first.
      start: (people, 2) position at t0 (metres); t0: (people,) seconds.
      speed, heading: (people,) the current motion from the observed rows.
      truth: (people, steps, 2) true positions at t0 + dt, t0 + 2 dt, ... (NaN past the track's end).
      valid: (people, steps) bool, where the truth exists.
      dt: seconds a step; skipped: people left out by the filter, or with too few rows.
      unknown_velocity: those of `skipped` the filter keeps, left out for a NaN velocity in an observed row.
    """

    person_id: np.ndarray
    observed: np.ndarray
    start: np.ndarray
    t0: np.ndarray
    speed: np.ndarray
    heading: np.ndarray
    truth: np.ndarray
    valid: np.ndarray
    dt: float
    skipped: int
    unknown_velocity: int = 0

    def __len__(self) -> int:
        return int(self.person_id.shape[0])


def kept(time, x, y, observe: int, dt: float) -> bool:
    """Whether a person's rows (time order) pass the published client's filter (module docstring)."""
    time, x, y = (real_array(a, n, finite=False) for a, n in ((time, "time"), (x, "x"), (y, "y")))
    if time.ndim != 1 or time.shape != x.shape or time.shape != y.shape:
        raise InputError(f"time, x, y: one person's rows, 1-D of one length, got {time.shape}, {x.shape}, {y.shape}")
    if not whole(observe, 0):
        raise InputError(f"observe: a whole number of rows >= 0, got {observe!r:.60}")
    dt = scalar(dt, "dt", lambda v: v > 0, "a positive number of seconds")
    if time.size <= observe + 1 or time[-1] - time[observe] < dt:
        return False
    if time.size > IDLE_ROWS:
        moved = np.hypot(x[IDLE_ROWS:] - x[:-IDLE_ROWS], y[IDLE_ROWS:] - y[:-IDLE_ROWS])
        if (moved < IDLE_METRES).any():
            return False
    return True


def prediction_cases(tracks: Tracks, observe: int, horizon: float, dt: float, people=None) -> Cases:
    """Each kept person's start, current motion and truth to `horizon` seconds.

    Args:
      tracks: every row of the people (standing rows included: the reader's min_speed 0).
      observe: rows observed before the start (>= 1); horizon: seconds to predict, cut to whole steps of
        `dt` seconds (the truth has `floor(horizon / dt)` steps); dt: seconds a step.
      people: person ids to consider (default all), e.g. those a map never saw.
    """
    if not isinstance(tracks, Tracks):
        raise InputError(f"tracks: a bff_jax Tracks (read_curated_csv, ...), got {type(tracks).__name__}")
    if not whole(observe, 1):
        raise InputError(f"observe: a whole number of rows >= 1, got {observe!r}")
    horizon, dt = (
        scalar(v, n, lambda v: v > 0, "a positive number of seconds") for n, v in (("horizon", horizon), ("dt", dt))
    )
    if horizon < dt:
        raise InputError(f"horizon: {horizon} s is shorter than one step of {dt} s")
    if not horizon / dt < MAX_STEPS:
        raise InputError(f"horizon, dt: {horizon / dt:.3g} steps of {dt:g} s, more than {MAX_STEPS:,}")
    if people is not None:
        people = person_ids(people, "people")
    steps = int(round(horizon / dt, 6))
    for name in ("time", "x", "y", "motion_angle"):
        if not np.isfinite(getattr(tracks, name)).all():
            raise InputError(f"tracks: {name} holds values that are not finite numbers (the readers drop such rows)")
    if (tracks.velocity >= MAX_SPEED).any():
        fast = int((tracks.velocity >= MAX_SPEED).sum())
        raise InputError(f"tracks: {fast:,} rows have a velocity of {MAX_SPEED:g} m/s or more: velocities are m/s")
    if (tracks.velocity < 0).any():
        raise InputError(f"tracks: {int((tracks.velocity < 0).sum()):,} rows have a negative velocity (a speed, >= 0)")
    if tracks.person_id.dtype.kind == "u" and tracks.person_id.max(initial=0) > np.iinfo(np.int64).max:
        raise InputError("tracks: person ids past 2^63 - 1 (int64 holds the ids)")
    # Rows of one person at one time go by place: the same cases whatever the file's order.
    order = np.lexsort((tracks.y, tracks.x, tracks.time, tracks.person_id))
    pid, t, x, y = tracks.person_id[order], tracks.time[order], tracks.x[order], tracks.y[order]
    v, a = tracks.velocity[order], tracks.motion_angle[order]
    ids, first = np.unique(pid, return_index=True)
    bounds = np.append(first, pid.size)
    wanted = None if people is None else set(np.asarray(people).tolist())
    rows: list[tuple] = []
    skipped = unknown = 0
    for i, person in enumerate(ids):
        if wanted is not None and person not in wanted:
            continue
        s = slice(bounds[i], bounds[i + 1])
        if not kept(t[s], x[s], y[s], observe, dt) or not np.isfinite(v[s][:observe]).all():
            skipped += 1
            unknown += kept(t[s], x[s], y[s], observe, dt)
            continue
        t0 = t[s][observe]
        times = t0 + dt * np.arange(1, steps + 1)
        ok = times <= t[s][-1] + 1e-6 * dt
        truth = np.stack([np.interp(times, t[s], x[s]), np.interp(times, t[s], y[s])], -1)
        truth[~ok] = np.nan
        seen = np.stack([x[s][:observe], y[s][:observe]], -1)
        rows.append((person, (x[s][observe], y[s][observe]), t0, v[s][:observe], a[s][:observe], truth, ok, seen))
    if not rows and wanted is not None and not wanted & set(ids.tolist()):
        raise InputError(f"people: none of the {len(wanted):,} ids given is a person of the tracks")
    if not rows:
        why = f", {unknown:,} of them for an unknown (NaN) velocity in their observed rows" if unknown else ""
        raise InputError(
            f"tracks: no person passes the filter (observe {observe} rows, dt {dt:.4g} s); {skipped:,} left out{why}"
        )
    speed, heading = current_motion(np.stack([r[3] for r in rows]), np.stack([r[4] for r in rows]))
    return Cases(
        person_id=np.array([r[0] for r in rows], np.int64),
        observed=np.stack([r[7] for r in rows]),
        start=np.array([r[1] for r in rows], np.float64),
        t0=np.array([r[2] for r in rows], np.float64),
        speed=speed,
        heading=heading,
        truth=np.stack([r[5] for r in rows]),
        valid=np.stack([r[6] for r in rows]),
        dt=float(dt),
        skipped=skipped,
        unknown_velocity=unknown,
    )


def displacement_errors(predicted, truth) -> np.ndarray:
    """(people, samples, steps) metres between predicted (people, samples, steps, 2) and true (people, steps, 2)
    positions (NaN where the truth is)."""
    predicted, truth = real_array(predicted, "predicted", finite=False), real_array(truth, "truth", finite=False)
    if (
        predicted.ndim != 4
        or truth.ndim != 3
        or truth.shape[-1] != 2
        or predicted.shape[2:] != truth.shape[1:]
        or predicted.shape[0] != truth.shape[0]
    ):
        raise InputError(
            f"predicted (people, samples, steps, 2), truth (people, steps, 2): got {predicted.shape}, {truth.shape}"
        )
    with np.errstate(over="ignore", invalid="ignore"):  # a point past float64's range is infinitely far: inf
        d = predicted - truth[:, None]
        return np.hypot(d[..., 0], d[..., 1])  # no overflow where the squares would


def horizon_errors(errors, valid, steps: int) -> dict[str, np.ndarray]:
    """{"ade_mean", "ade_best", "fde_mean", "fde_best"}: (people,) errors at the horizon of `steps` steps,
    over the samples still running there (a sample that ended before it, NaN errors, is left out, as the
    published client averages its futures); NaN for people whose truth does not reach the horizon or whose
    samples all ended.

    Args:
      errors: (people, samples, total steps) `displacement_errors`; valid: (people, total steps).
    """
    errors, valid = real_array(errors, "errors", finite=False), np.asarray(valid)
    if valid.dtype != bool:
        raise InputError(f"valid: a bool array (where the truth exists), got {valid.dtype}")
    if not whole(steps):
        raise InputError(f"steps: a whole number of steps, got {steps!r}")
    if errors.ndim != 3 or valid.shape != (errors.shape[0], errors.shape[2]) or errors.shape[1] < 1:
        raise InputError(f"errors (people, samples, steps), valid (people, steps): got {errors.shape}, {valid.shape}")
    if not 1 <= steps <= errors.shape[2]:
        raise InputError(f"steps: the horizon must be 1 to {errors.shape[2]} steps, got {steps}")
    if (errors < 0).any():
        raise InputError(f"errors: distances must be >= 0 m, got min {np.nanmin(errors):g}")
    e = errors[:, :, :steps]
    running = ~np.isnan(e).any(-1)  # an infinite error (a sample past float64's range) still counts
    count = running.sum(1)
    ade = np.where(running, e.mean(-1), 0.0)
    fde = np.where(running, e[:, :, -1], 0.0)
    some = count > 0
    out = {
        "ade_mean": ade.sum(1) / np.maximum(count, 1),
        "ade_best": np.where(running, ade, np.inf).min(1),
        "fde_mean": fde.sum(1) / np.maximum(count, 1),
        "fde_best": np.where(running, fde, np.inf).min(1),
    }
    reach = valid[:, steps - 1] & some
    return {k: np.where(reach, v, np.nan) for k, v in out.items()}


def paired_interval(a, b, rng: np.random.Generator, resamples: int = 2000, level: float = 0.95) -> dict:
    """Mean of a - b over the pairs where both exist, with a bootstrap interval over the pairs.

    Args:
      a, b: (pairs,) per-person errors of two methods on the same (person, horizon) pairs (NaN: no pair; an
        infinite error is refused).
    """
    a, b = real_array(a, "a", finite=False), real_array(b, "b", finite=False)
    if a.shape != b.shape or a.ndim != 1:
        raise InputError(f"a, b: must be (pairs,) of one shape, got {a.shape} and {b.shape}")
    if not isinstance(rng, np.random.Generator):
        raise InputError(f"rng: a numpy Generator (np.random.default_rng(seed)), got {type(rng).__name__}")
    if not whole(resamples, 1, 100_000):
        raise InputError(f"resamples: a whole number from 1 to 100,000, got {resamples!r}")
    scalar(level, "level", lambda v: 0 < v < 1, "a coverage between 0 and 1")
    if a.size * resamples > MAX_BOOTSTRAP:
        raise InputError(f"a, b: {a.size:,} pairs x {resamples:,} resamples is more than {MAX_BOOTSTRAP:,} draws")
    both = ~np.isnan(a) & ~np.isnan(b)
    if both.any() and np.abs(np.concatenate([a[both], b[both]])).max() > MAX_ERROR:
        raise InputError(f"a, b: errors beyond {MAX_ERROR:.0e} m (a map in another frame?)")
    d = (a - b)[both]
    if d.size == 0:
        return {"pairs": 0, "mean": math.nan, "low": math.nan, "high": math.nan}
    means = d[rng.integers(0, d.size, (resamples, d.size))].mean(1)
    tail = 100 * (1 - level) / 2
    return {
        "pairs": int(d.size),
        "mean": float(d.mean()),
        "low": float(np.percentile(means, tail)),
        "high": float(np.percentile(means, 100 - tail)),
    }


def horizon_steps(horizons, dt: float, steps: int) -> dict[float, int]:
    """{seconds: steps} of each horizon (seconds) as the nearest whole number of steps (halves up; at least one), those
    within `steps`, and `steps` itself; keyed by the time those steps take."""
    dt = scalar(dt, "dt", lambda v: v >= 1e-9, "a number of seconds >= 1e-9")
    if not whole(steps, 1):
        raise InputError(f"steps: a whole number >= 1, got {steps!r}")
    h = real_array(horizons, "horizons", finite=False) if np.ndim(horizons) == 1 else np.array([np.nan])
    if not (np.all(np.isfinite(h)) and np.all(h > 0)):
        raise InputError(f"horizons: a sequence of positive seconds, got {horizons!r}")
    with np.errstate(over="ignore"):  # a horizon of 1e308 s is past every step
        # Halves go up, past the rounding of x / dt (0.35 / 0.1 is 3.4999999999999996): 0.25 s of 0.1 s is 3 steps.
        wanted = {max(1, math.floor(float(x) / dt + 0.5 + 1e-9)) for x in h if x / dt <= steps} | {steps}
    return {float(f"{n * dt:.10g}"): n for n in sorted(wanted) if n <= steps}


def summary_table(errors: dict[str, np.ndarray], valid, horizons: dict[float, int]) -> dict:
    """{method: {horizon: {"pairs", "ade_mean", "ade_best", "fde_mean", "fde_best"}}}: mean over the people
    every method has at the horizon (their truth reaches it and some sample is still running).

    Args:
      errors: method -> (people, samples, steps) `displacement_errors` (samples may differ between methods).
      valid: (people, steps) where the truth exists; horizons: `horizon_steps`.
    """
    if not isinstance(errors, dict) or not errors or not isinstance(horizons, dict):
        raise InputError("errors, horizons: a dict {method: errors} with one or more methods, and horizon_steps' dict")
    per_method = {m: {h: horizon_errors(e, valid, n) for h, n in horizons.items()} for m, e in errors.items()}
    out: dict = {}
    for method, rows in per_method.items():
        out[method] = {}
        for h in horizons:
            per = rows[h]
            reach = np.all([~np.isnan(r[h]["ade_mean"]) for r in per_method.values()], axis=0)
            row: dict = {"pairs": int(reach.sum())}
            row |= {k: float(np.mean(v[reach])) if reach.any() else math.nan for k, v in per.items()}
            out[method][h] = row
    return out


def markdown_table(table: dict, part: str = "mean") -> str:
    """`summary_table` as Markdown: a row per method, ADE / FDE (metres) per horizon; part "mean" or "best"."""
    if part not in ("mean", "best"):
        raise InputError(f'part: "mean" or "best", got {part!r:.60}')
    if not isinstance(table, dict) or not all(isinstance(rows, dict) for rows in table.values()):
        raise InputError("table: summary_table's dict {method: {horizon: row}}")
    methods = list(table)
    if not methods:
        raise InputError("table: summary_table's dict with one or more methods")
    horizons = list(table[methods[0]])
    keys = {"pairs", f"ade_{part}", f"fde_{part}"}
    for m in methods:
        if list(table[m]) != horizons:
            raise InputError(f"table: method {m!r:.40} has other horizons than {methods[0]!r:.40}")
        if not all(isinstance(h, (int, float)) and not isinstance(h, bool) and h > 0 for h in horizons) or not all(
            isinstance(table[m][h], dict) for h in horizons
        ):
            raise InputError(f"table: method {m!r:.40}: horizons are seconds, rows dicts (summary_table's)")
        if not all(keys <= table[m][h].keys() for h in horizons):
            raise InputError(f"table: method {m!r:.40}: every row needs {', '.join(sorted(keys))} (summary_table's)")
        values = [table[m][h][k] for h in horizons for k in keys]
        if not all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) for v in values):
            raise InputError(f"table: method {m!r:.40}: its rows' pairs and errors must be numbers")
        if any(v < 0 for v in values):
            raise InputError(f"table: method {m!r:.40}: pairs and errors are >= 0 (metres, people)")
    header = ["method", *(f"{h:g} s" for h in horizons)]
    rows = [
        [m, *(f"{table[m][h][f'ade_{part}']:.2f} / {table[m][h][f'fde_{part}']:.2f}" for h in horizons)]
        for m in methods
    ]
    pairs = ", ".join(f"{h:g} s: {table[methods[0]][h]['pairs']}" for h in horizons)
    what = "mean over the samples" if part == "mean" else "best of the samples"
    return tables.markdown_table(header, rows) + f"\nADE / FDE in metres, {what}; people per horizon: {pairs}.\n"


def sampling_interval(tracks: Tracks) -> float:
    """The tracks' sampling interval (seconds): the median time between a person's successive rows."""
    if not isinstance(tracks, Tracks):
        raise InputError(f"tracks: a bff_jax Tracks (read_curated_csv, ...), got {type(tracks).__name__}")
    order = np.lexsort((tracks.time, tracks.person_id))
    t, pid = tracks.time[order], tracks.person_id[order]
    gaps = np.diff(t)[pid[1:] == pid[:-1]]
    gaps = gaps[gaps > 0]
    if gaps.size == 0:
        raise InputError("tracks: no person has two rows at different times; give the step")
    return float(np.median(gaps))
