"""Long-term motion prediction over a map of dynamics: sampled futures, CLiFF-LHMP's step on BFF maps.

A sample starts at a person's current position, speed and heading and, at
every step of `dt` seconds, draws a direction from the map cell under it,
turns towards it and walks on at the same speed:

    lam = confidence * exp(-beta * d**2),  d = the drawn direction minus the heading (wrapped),
    heading' = circular mean of (drawn, heading) weighted (lam, 1 - lam).

With confidence 1 this is the published step (Zhu et al., IROS 2023). A
direction is drawn as one of the k bins, then (`within="uniform"`) uniformly
inside the bin's 2 pi / k, or (`within="centre"`) at its centre. Cells with no
model (all-zero probabilities) and positions off the map leave the heading
as it is (`unmapped="walk"`: a sample may walk out of a camera's view), or
end the sample there (`unmapped="end"`, the published client's rule: a
future is only as long as the map under it; its later positions are NaN
and scoring averages the samples still running). A step that would end
in or crosses a blocked pixel (the segment checked every half pixel, at
most `MAX_CHECKS` points), from a free one, is handled by `walls`: "none"
walks through, "stop" halts the sample there for good, "resample" draws
again (`tries` directions at once, turned by the kernel, the first free one
taken; when none is, the least turn from the heading that is free, in steps
of 30 degrees: along a wall met head-on; the sample waits a step when no
turn is free).

Over a CLiFF-map itself (`cliff_motion_map`), a step does what the
published client does: of the locations within `radius`, it takes the best
observed (highest observation_ratio; ties go to the nearest, not to file
order) or the nearest, draws one of its components by weight and a heading
from that component's wrapped normal (mean angle, variance cov11), then
turns as above. No location within the radius is a cell with no model.

Every sample's random stream is `key` folded with the person id's two
32-bit halves, split per sample, then per step: a person's futures do not
depend on who else is predicted. Futures are rolled out from the grid's
origin in float32 and returned in world metres as float64.
"""

from __future__ import annotations

import functools
import math
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bff_jax._checks import real_array, scalar, whole
from bff_jax._system import check_memory
from bff_jax.cliff_maps import CliffMap, check_cliff
from bff_jax.defaults import MAX_SPEED as MAX_SPEED
from bff_jax.errors import InputError
from bff_jax.grid import Grid, cell_floor, check_grid
from bff_jax.io.maps import OccupancyMap

Within = Literal["uniform", "centre"]
Walls = Literal["none", "stop", "resample"]
Unmapped = Literal["walk", "end"]
Choose = Literal["observed", "nearest"]
WITHIN: tuple[str, ...] = ("uniform", "centre")
WALLS: tuple[str, ...] = ("none", "stop", "resample")
UNMAPPED: tuple[str, ...] = ("walk", "end")
CHOOSE: tuple[str, ...] = ("observed", "nearest")
MAX_INDEX_SIDE = 2048  # cells a side of a CLiFF-map's location index, at most (larger maps get larger cells)
PEER_SIGMA = 1.5  # the published current-motion filter: Gaussian weights over the observed steps
MAX_SIGMA = 100.0  # radians: a wrapped normal this wide is uniform already (and float32 keeps its draws)
MAX_BETA = 1e6  # the kernel exp(-beta d^2) at this beta is a delta already; past it float32 overflows
MAX_REACH = 1e7  # metres a future may walk at most (a unit mistaken past it)
FLOAT32_REACH = 1e5  # metres from the map's origin a sampled future may reach: float32 keeps millimetres within it
MAX_DT = 1e5  # seconds a step, at most (a day and more): float32 keeps speed x dt finite
MAX_CHECKS = 32  # points a step's segment is checked at against walls: every half pixel, at most this many
# Turns tried, least first, when every drawn direction of a "resample" step is blocked: +-30, +-60, ... 180 degrees.
FAN = np.array([sign * j * np.pi / 6 for j in range(1, 7) for sign in (1, -1)][:-1], np.float32)


class MotionMap(NamedTuple):
    """A map of dynamics and the pixels a walker cannot enter, as arrays (a pytree).

    Attributes:
      probabilities: (rows, cols, k) float32 direction probabilities; all zero where a cell has no model.
      confidence: (rows, cols) float32 in [0, 1], the map's weight against the current heading (1: the
        published step).
      origin: (2,) the grid's lower-left corner (metres, from `reference`); resolution: () its cell side.
      blocked: (height, width) bool, pixels a walker cannot enter, row 0 at the lowest y.
      blocked_origin: (2,) the pixels' lower-left corner (from `reference`); blocked_resolution: () the
        pixel side.
      reference: (2,) float64, the world point (the grid's origin) the futures are rolled out from, so that
        float32 keeps centimetres in UTM-sized coordinates.
    """

    probabilities: jax.Array
    confidence: jax.Array
    origin: jax.Array
    resolution: jax.Array
    blocked: jax.Array
    blocked_origin: jax.Array
    blocked_resolution: jax.Array
    reference: np.ndarray


def motion_map(
    probabilities,
    grid: Grid,
    occupancy: OccupancyMap | None = None,
    unknown: float = 1.0,
    confidence=None,
    sharpen: float = 1.0,
) -> MotionMap:
    """A `MotionMap` from (rows, cols, k) probabilities on `grid` and an occupancy map.

    Args:
      probabilities: (rows, cols, k), each cell's row summing to 1, or all zero where it has no model.
      grid: their cells.
      occupancy: the walls (occupied pixels block); None: nothing blocks.
      unknown: what unknown pixels are, as in prior maps: 1 occupied (unexplored space), 0 free (outside a
        camera's view: a walker may leave it).
      confidence: (rows, cols) in [0, 1] (`concentration_confidence`), default 1 everywhere.
      sharpen: draw directions from p**sharpen (renormalised): 1 the map as it is, above 1 its likely
        directions more often (a prior made for the log score spreads its mass wide).
    """
    check_grid(grid)
    p = np.asarray(probabilities)
    if p.ndim != 3 or p.shape[:2] != grid.shape or p.shape[2] < 2 or not np.issubdtype(p.dtype, np.floating):
        raise InputError(
            f"probabilities: must be (rows, cols, k) floats on the grid {grid.shape} with k >= 2 directions, "
            f"got {p.shape} {p.dtype}"
        )
    sums = p.sum(-1)
    if not np.all(np.isfinite(p)) or (p < 0).any() or not np.all((np.abs(sums - 1) < 1e-3) | (sums == 0)):
        raise InputError("probabilities: each cell must sum to 1 (or be all zero: no model), finite and >= 0")
    sharpen = scalar(sharpen, "sharpen", lambda v: 0 < v < 100, "a number in (0, 100)")
    if sharpen != 1.0:
        p = np.where(sums[..., None] > 0, p.astype(np.float64) ** sharpen, 0.0)
        p = p / np.where(p.sum(-1, keepdims=True) > 0, p.sum(-1, keepdims=True), 1.0)
    _check_unknown(unknown)
    conf = np.ones(grid.shape) if confidence is None else real_array(confidence, "confidence", grid.shape)
    if not np.all((conf >= 0) & (conf <= 1)):
        raise InputError(f"confidence: must be (rows, cols) {grid.shape} in [0, 1], got shape {conf.shape}")
    reference = np.asarray(grid.origin, np.float64)
    blocked, blocked_origin, blocked_resolution = _walls(occupancy, unknown, reference, grid.resolution)
    return MotionMap(
        jnp.asarray(p, jnp.float32),
        jnp.asarray(conf),
        jnp.zeros(2, jnp.float32),
        jnp.asarray(grid.resolution, jnp.float32),
        blocked,
        blocked_origin,
        blocked_resolution,
        reference,
    )


def blocked_pixels(occupancy: OccupancyMap, unknown: float) -> np.ndarray:
    """(height, width) bool, the pixels a walker cannot enter: occupied ones, and unknown ones where `unknown`
    says unknown space is occupied (>= 0.5)."""
    if not isinstance(occupancy, OccupancyMap):
        raise InputError(f"occupancy: expected an OccupancyMap, got {type(occupancy).__name__}")
    unknown = _check_unknown(unknown)
    return occupancy.occupied | (occupancy.unknown & (unknown >= 0.5))


def _check_unknown(unknown) -> float:
    return scalar(
        unknown, "unknown", lambda v: 0 <= v <= 1, "a number in [0, 1] (1: unknown space is occupied, 0: free)"
    )


def _walls(occupancy: OccupancyMap | None, unknown: float, reference: np.ndarray, resolution: float):
    """(blocked, blocked_origin, blocked_resolution) device arrays, the origin from `reference`."""
    if occupancy is None:
        blocked, origin, res = np.zeros((1, 1), bool), np.asarray(reference), resolution
    else:
        blocked, origin, res = blocked_pixels(occupancy, unknown), np.asarray(occupancy.origin), occupancy.resolution
    offset = origin.astype(np.float64) - reference
    return jnp.asarray(blocked), jnp.asarray(offset, jnp.float32), jnp.asarray(res, jnp.float32)


class CliffMotionMap(NamedTuple):
    """A CLiFF-map's locations and mixtures as arrays, stepped on as the published client does (a pytree).

    Attributes:
      xy: (L, 2) float32 locations, metres from `reference`.
      angle: (L, M) mean motion angle of each component; sigma: (L, M) its spread, sqrt(cov11), radians.
      log_weight: (L, M) log of the normalised (and sharpened) weights, -inf for padding.
      rank: (L,) what a step prefers among the locations within reach: observation_ratio ("observed"), or 0
        everywhere ("nearest"); ties go to the nearest.
      radius: () metres a location reaches.
      bucket: (rows, cols) int32, each cell of an index grid's row in `candidates` (0: no location in reach).
      candidates: (B, C) int32, the locations of each bucket (-1 pads): a step looks at the C locations of its
        index cell's bucket only. Empty cells share bucket 0, so a map with a few far locations stays small.
      index_origin: (2,) the index grid's lower-left corner (from `reference`); index_cell: () its cell side,
        at least `radius`.
      blocked, blocked_origin, blocked_resolution, reference: as in `MotionMap`.
    """

    xy: jax.Array
    angle: jax.Array
    sigma: jax.Array
    log_weight: jax.Array
    rank: jax.Array
    radius: jax.Array
    bucket: jax.Array
    candidates: jax.Array
    index_origin: jax.Array
    index_cell: jax.Array
    blocked: jax.Array
    blocked_origin: jax.Array
    blocked_resolution: jax.Array
    reference: np.ndarray


def cliff_motion_map(
    cliff: CliffMap,
    radius: float,
    occupancy: OccupancyMap | None = None,
    unknown: float = 1.0,
    choose: Choose = "observed",
    sharpen: float = 1.0,
) -> CliffMotionMap:
    """A `CliffMotionMap` of a CLiFF-map's locations with a component weight above 0.

    Args:
      cliff: the map (`bff_jax.io.cliff.read_cliff`).
      radius: metres within which a location is found (the published client compares a squared distance
        with its radius: its `--radius r` is a distance of sqrt(r)).
      occupancy, unknown: the walls, as in `motion_map`.
      choose: "observed", the location with the highest observation_ratio within the radius (the client's
        rule; a map without ratios falls back to the nearest), or "nearest".
      sharpen: components tempered as a power of the mixture would be: weights**sharpen, variances / sharpen
        (a spread beyond `MAX_SIGMA` radians is that one: uniform).
    """
    check_cliff(cliff)
    radius = scalar(
        radius, "radius", lambda v: 0 < v < MAX_REACH, f"a positive distance in metres, below {MAX_REACH:.0e}"
    )
    if choose not in CHOOSE:
        raise InputError(f"choose: one of {', '.join(CHOOSE)}, got {choose!r}")
    sharpen = scalar(sharpen, "sharpen", lambda v: 0 < v < 100, "a number in (0, 100)")
    _check_unknown(unknown)
    weight = np.asarray(cliff.weight, np.float64)
    kept = (weight > 0).any(1)
    xy = np.asarray(cliff.xy, np.float64)[kept]
    top = weight[kept].max(1, keepdims=True)
    with np.errstate(under="ignore"):
        w = (weight[kept] / top) ** sharpen  # in [0, 1] before the power: no overflow
    w = np.where(w.max(1, keepdims=True) > 0, w, weight[kept] == top)  # all but the largest underflowed
    w = w / w.sum(1, keepdims=True)
    with np.errstate(divide="ignore"):
        log_w = np.where(w > 0, np.log(np.where(w > 0, w, 1.0)), -np.inf)
    sigma = np.minimum(np.sqrt(np.asarray(cliff.cov, np.float64)[kept][..., 0, 0] / sharpen), MAX_SIGMA)
    ratio = np.asarray(cliff.observation_ratio, np.float64)[kept]
    rank = np.zeros(len(xy))
    if choose == "observed" and np.isfinite(ratio).any():  # whole ranks, exact in float32; no ratio: last
        order = np.unique(ratio[np.isfinite(ratio)], return_inverse=True)[1]
        rank = np.full(len(xy), -1.0)
        rank[np.isfinite(ratio)] = order
    reference = xy.min(0)
    bucket, candidates, index_origin, index_cell = _location_index(xy - reference, radius)
    blocked, blocked_origin, blocked_resolution = _walls(occupancy, unknown, reference, radius)
    return CliffMotionMap(
        jnp.asarray(xy - reference, jnp.float32),
        jnp.asarray(np.asarray(cliff.angle, np.float64)[kept], jnp.float32),
        jnp.asarray(sigma, jnp.float32),
        jnp.asarray(log_w, jnp.float32),
        jnp.asarray(rank, jnp.float32),
        jnp.asarray(radius, jnp.float32),
        jnp.asarray(bucket),
        jnp.asarray(candidates),
        jnp.asarray(index_origin, jnp.float32),
        jnp.asarray(index_cell, jnp.float32),
        blocked,
        blocked_origin,
        blocked_resolution,
        reference,
    )


def _location_index(xy: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(rows, cols) each index cell's bucket, (B, C) each bucket's locations in the cell's 3 x 3 neighbourhood
    (-1 padded, in file order, bucket 0 empty), the index's origin and cell side (>= radius, so a neighbourhood
    holds every location within reach)."""
    span = float(np.max(xy.max(0) - xy.min(0)))
    cell = max(radius, span / (MAX_INDEX_SIDE - 3))  # home cells 1 .. side - 2, with rounding to spare
    origin = xy.min(0) - cell
    home = np.floor((xy - origin) / cell).astype(np.int64)
    rows, cols = int(home[:, 1].max()) + 2, int(home[:, 0].max()) + 2
    offsets = np.array([(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1)])
    r = (home[None, :, 1] + offsets[:, None, 0]).ravel()
    c = (home[None, :, 0] + offsets[:, None, 1]).ravel()
    loc = np.tile(np.arange(len(xy)), len(offsets))
    order = np.lexsort((loc, r * cols + c))
    flat, loc = (r * cols + c)[order], loc[order]
    cells, which = np.unique(flat, return_inverse=True)
    slot = np.arange(len(flat)) - np.searchsorted(flat, flat, side="left")
    width = int(slot.max()) + 1
    check_memory(
        4.0 * (rows * cols + (len(cells) + 1) * width),
        f"the index of {len(xy):,} locations ({rows:,} x {cols:,} cells of {cell:.3g} m, up to {width:,} each)",
        "a larger radius, or a map without stray far locations",
    )
    candidates = np.full((len(cells) + 1, width), -1, np.int32)
    candidates[which + 1, slot] = loc
    bucket = np.zeros(rows * cols, np.int32)
    bucket[cells] = np.arange(1, len(cells) + 1)
    return bucket.reshape(rows, cols), candidates, origin, cell


def concentration_confidence(concentration, half: float):
    """(rows, cols) c / (c + half): a cell's weight against the heading from its concentration c = N + alpha
    (half: the concentration that gets weight 1/2); an unsure map bends a path less."""
    c = real_array(concentration, "concentration")
    half = scalar(half, "half", lambda v: v > 0, "a positive concentration")
    if (c < 0).any():
        raise InputError("concentration: must be finite and >= 0")
    with np.errstate(over="ignore"):  # half / c past float64 is a weight of 0
        return np.where(c > 0, 1.0 / (1.0 + half / np.where(c > 0, c, 1.0)), 0.0).astype(np.float32)


def current_motion(speed, angle, sigma: float = PEER_SIGMA) -> tuple[np.ndarray, np.ndarray]:
    """(people,) speed and heading (radians in [0, 2 pi)) from each person's observed steps, the latest
    weighted most: Gaussian weights exp(-t**2 / (2 sigma**2)) for t = 1 (the latest) ... observe, a weighted
    mean of the speeds and a weighted circular mean of the angles, as the published method filters them.

    Args:
      speed, angle: (people, observe) the observed rows' speed (m/s) and motion angle (radians), oldest first.
    """
    sigma = scalar(sigma, "sigma", lambda v: 1e-3 <= v <= 1e6, "a number of rows from 0.001 to 1e6")
    speed, angle = real_array(speed, "speed"), real_array(angle, "angle")
    if speed.ndim != 2 or speed.shape != angle.shape or speed.shape[1] < 1:
        raise InputError(f"speed, angle: must both be (people, observe), got {speed.shape} and {angle.shape}")
    if (speed < 0).any():
        raise InputError(f"speed: must be >= 0 m/s, got min {speed.min():g}")
    t = np.arange(speed.shape[1], 0, -1, dtype=np.float64)  # the latest row is t = 1
    with np.errstate(under="ignore"):
        g = np.exp(-(t**2 - 1) / (2 * sigma**2))  # relative to the latest row's: never all zero
    g /= g.sum()
    heading = np.mod(np.arctan2((np.sin(angle) * g).sum(1), (np.cos(angle) * g).sum(1)), 2 * math.pi)
    return (speed * g).sum(1), np.where(heading >= 2 * math.pi, 0.0, heading)


def _lookup(origin, resolution, shape, xy):
    col = cell_floor(xy[..., 0], origin[0], resolution).astype(jnp.int32)
    row = cell_floor(xy[..., 1], origin[1], resolution).astype(jnp.int32)
    inside = (row >= 0) & (row < shape[0]) & (col >= 0) & (col < shape[1])
    return jnp.clip(row, 0, shape[0] - 1), jnp.clip(col, 0, shape[1] - 1), inside


def _blocked(mod: MotionMap | CliffMotionMap, xy):
    row, col, inside = _lookup(mod.blocked_origin, mod.blocked_resolution, mod.blocked.shape, xy)
    return inside & mod.blocked[row, col]


class _Static(NamedTuple):
    """The rollout's settings that shape its program (one compilation each)."""

    steps: int
    samples: int
    within: str
    walls: str
    unmapped: str
    tries: int
    checks: int


def _grid_directions(mod: MotionMap, key, pos, tries: int, within: str):
    """((tries,) drawn headings, whether the cell under `pos` has a model, its confidence)."""
    row, col, inside = _lookup(mod.origin, mod.resolution, mod.probabilities.shape[:2], pos)
    p = mod.probabilities[row, col]
    has = inside & (p.sum() > 0)
    k_bin, k_off = jax.random.split(key)
    bins = jax.random.categorical(k_bin, jnp.log(jnp.where(has, p, 1.0)), shape=(tries,))
    offset = jax.random.uniform(k_off, (tries,), jnp.float32, -0.5, 0.5) if within == "uniform" else 0.0
    return (bins + offset) * (2 * jnp.pi / p.shape[-1]), has, mod.confidence[row, col]


def _cliff_directions(mod: CliffMotionMap, key, pos, tries: int):
    """((tries,) headings drawn from the chosen location's mixture, whether a location is within reach, 1)."""
    row, col, inside = _lookup(mod.index_origin, mod.index_cell, mod.bucket.shape, pos)
    index = mod.candidates[mod.bucket[row, col]]
    safe = jnp.maximum(index, 0)
    d2 = jnp.sum((mod.xy[safe] - pos[None, :]) ** 2, -1)
    near = inside & (index >= 0) & (d2 <= mod.radius**2)
    rank = jnp.where(near, mod.rank[safe], -jnp.inf)
    best = safe[jnp.argmax(jnp.where(near & (rank == rank.max()), -d2, -jnp.inf))]
    k_comp, k_angle = jax.random.split(key)
    component = jax.random.categorical(k_comp, mod.log_weight[best], shape=(tries,))
    drawn = mod.angle[best, component] + mod.sigma[best, component] * jax.random.normal(k_angle, (tries,), jnp.float32)
    return drawn, near.any(), jnp.asarray(1.0)


def _sample(mod: MotionMap | CliffMotionMap, key, start, speed, heading, dt, beta, static: _Static):
    within, walls, unmapped, tries, checks = static.within, static.walls, static.unmapped, static.tries, static.checks

    def step(carry, key):
        pos, theta, halted, ended = carry
        if isinstance(mod, CliffMotionMap):
            drawn, has, confidence = _cliff_directions(mod, key, pos, tries)
        else:
            drawn, has, confidence = _grid_directions(mod, key, pos, tries, within)
        if unmapped == "end":
            ended = ended | ~has
        d = jnp.arctan2(jnp.sin(drawn - theta), jnp.cos(drawn - theta))
        lam = confidence * jnp.exp(-beta * d**2)
        turned = jnp.arctan2(
            lam * jnp.sin(drawn) + (1 - lam) * jnp.sin(theta), lam * jnp.cos(drawn) + (1 - lam) * jnp.cos(theta)
        )
        turned = jnp.where(has, turned, theta)
        if walls == "resample":  # then the least turn from the heading that is free: along a wall met head-on
            turned = jnp.concatenate([turned, theta + FAN])
        moved = pos[None, :] + (speed * dt) * jnp.stack([jnp.cos(turned), jnp.sin(turned)], -1)
        along = jnp.arange(1, checks + 1, dtype=moved.dtype) / checks  # points along each step's segment
        points = pos[None, None, :] + along[None, :, None] * (moved - pos[None, :])[:, None, :]
        inside_wall = _blocked(mod, pos)  # tracking noise, or walls a laser saw thick: walk out freely
        free = ~_blocked(mod, points).any(-1) | inside_wall
        if walls == "resample":
            pick, ok = jnp.argmax(free), free.any()
        else:
            pick, ok = jnp.asarray(0), free[0] if walls == "stop" else jnp.asarray(True)
        go = ok & ~halted
        pos = jnp.where(go, moved[pick], pos)
        theta = jnp.where(go, turned[pick], theta)
        if walls == "stop":
            halted = halted | ~ok
        return (pos, theta, halted, ended), jnp.where(ended, jnp.nan, pos)

    no = jnp.asarray(False)
    _, path = jax.lax.scan(step, (start, heading, no, no), jax.random.split(key, static.steps))
    return path


def rollout(
    key,
    mod: MotionMap | CliffMotionMap,
    person_id,
    start,
    speed,
    heading,
    *,
    steps: int,
    samples: int,
    dt,
    beta=1.0,
    within: Within = "uniform",
    walls: Walls = "resample",
    unmapped: Unmapped = "walk",
    tries: int = 8,
):
    """(people, samples, steps, 2) float64 sampled positions at dt, 2 dt, ..., steps dt after the start (NaN
    from where a sample ended, with `unmapped="end"`).

    Args:
      key: a PRNG key; person_id: (people,) int ids, folded into it per person (both 32-bit halves): a
        person's futures do not depend on who else is predicted, and two rows of one id share their draws.
      mod: the map (`motion_map`, or `cliff_motion_map`: then `within` does not apply).
      start: (people, 2) current positions (metres); speed: (people,) m/s; heading: (people,) radians.
      steps, samples: static; dt: seconds a step; beta: the turning kernel's parameter (>= 0).
      within, walls, unmapped, tries: static, see the module's docstring.
    """
    typed = isinstance(key, jax.Array) and jnp.issubdtype(key.dtype, jax.dtypes.prng_key) and key.shape == ()
    legacy = isinstance(key, jax.Array) and key.dtype == jnp.uint32 and key.shape == (2,)  # jax.random.PRNGKey
    if not (typed or legacy):
        raise InputError(f"key: one PRNG key (jax.random.key(seed)), got {type(key).__name__} {np.shape(key)}")
    if not isinstance(mod, (MotionMap, CliffMotionMap)):
        raise InputError(
            f"mod: a MotionMap or CliffMotionMap (predict.rollout.motion_map, cliff_motion_map), got "
            f"{type(mod).__name__}"
        )
    people = np.shape(person_id)[0] if np.ndim(person_id) == 1 else -1
    if people < 1:
        raise InputError(f"person_id: must be (people,) ids with one or more people, got shape {np.shape(person_id)}")
    check_rollout_args(people, start, speed, heading, steps, samples, dt, beta, within, walls, tries)
    needed = 12.0 * people * samples * steps * 2  # float32 on the device, float64 returned
    check_memory(needed, f"steps, samples: {people:,} people x {samples:,} futures x {steps:,} steps")
    if unmapped not in UNMAPPED:
        raise InputError(f"unmapped: one of {', '.join(UNMAPPED)}, got {unmapped!r}")
    ids = np.asarray(person_id)
    if not np.issubdtype(ids.dtype, np.integer):
        raise InputError(f"person_id: must be integers, got {ids.dtype}")
    ids = ids.astype(np.int64).view(np.uint64)
    halves = np.stack([ids >> np.uint64(32), ids & np.uint64(0xFFFFFFFF)], -1).astype(np.uint32)
    step_max = float(np.max(speed)) * float(dt)
    checks = int(min(MAX_CHECKS, max(2, math.ceil(step_max / (0.5 * float(mod.blocked_resolution))))))
    relative = np.asarray(start, np.float64) - mod.reference
    if np.abs(relative).max() >= MAX_REACH:
        raise InputError(
            f"start: {np.abs(relative).max():.3g} m from the map, more than {MAX_REACH:.0e} m (its frame?)"
        )
    far = np.abs(relative).max() + float(np.max(speed, initial=0.0)) * float(dt) * steps
    if far >= FLOAT32_REACH:
        raise InputError(
            f"start, speed, dt, steps: futures would reach {far:.3g} m from the map's origin, past the "
            f"{FLOAT32_REACH:.0e} m within which float32 steps keep millimetres (people far off the map, or a "
            "horizon that long?)"
        )
    static = _Static(
        steps, samples, within, walls, unmapped, tries if walls == "resample" else 1, checks if walls != "none" else 1
    )
    path = _rollout(key, mod, halves, relative, speed, heading, dt, beta, static=static)
    return np.asarray(path, np.float64) + mod.reference


def _float32(a):
    a = jnp.asarray(a)
    return a.astype(jnp.float32) if jnp.issubdtype(a.dtype, jnp.floating) else a


@functools.partial(jax.jit, static_argnames="static")
def _rollout(key, mod, halves, start, speed, heading, dt, beta, *, static: _Static):
    def person_key(h):
        return jax.random.fold_in(jax.random.fold_in(key, h[0]), h[1])

    person_keys = jax.vmap(person_key)(halves)
    sample_keys = jax.vmap(lambda k: jax.random.split(k, static.samples))(person_keys)
    mod, dt, beta = jax.tree.map(_float32, (mod, dt, beta))  # one program, and one draw, with or without x64
    one = functools.partial(_sample, mod, dt=dt, beta=beta, static=static)
    per_sample = jax.vmap(one, (0, None, None, None))
    start, speed, heading = (jnp.asarray(a, jnp.float32) for a in (start, speed, heading))
    return jax.vmap(per_sample)(sample_keys, start, speed, heading)


MAX_HEADING = 1e6  # radians: a heading is an angle, not a count of turns
MAX_TRIES = 64  # direction draws per step at most for walls="resample" (8 by default)


def check_rollout_args(people: int, start, speed, heading, steps, samples, dt, beta, within, walls, tries) -> None:
    """InputError naming the first argument of `rollout` that is wrong (concrete values)."""
    for name, value, shape in (
        ("start", start, (people, 2)),
        ("speed", speed, (people,)),
        ("heading", heading, (people,)),
    ):
        real_array(value, name, shape)
    if (np.asarray(speed) < 0).any() or (np.asarray(speed) >= MAX_SPEED).any():
        raise InputError(f"speed: must be from 0 to {MAX_SPEED:g} m/s (people's metres per second?)")
    if np.abs(np.asarray(heading, np.float64)).max(initial=0.0) >= MAX_HEADING:
        raise InputError(f"heading: radians within +-{MAX_HEADING:g} (degrees? a unit mistaken?)")
    for name, value in (("steps", steps), ("samples", samples), ("tries", tries)):
        if not whole(value, 1):
            raise InputError(f"{name}: a whole number >= 1, got {value!r:.60}")
    if tries > MAX_TRIES:
        raise InputError(f"tries: at most {MAX_TRIES} draws of a direction per step, got {tries:,}")
    dt = scalar(dt, "dt", lambda v: 0 < v <= MAX_DT, f"the step must be positive seconds, at most {MAX_DT:.0e}")
    scalar(beta, "beta", lambda v: 0 <= v <= MAX_BETA, f"a finite number >= 0 (at most {MAX_BETA:g})")
    reach = float(np.max(speed, initial=0.0)) * float(dt) * float(steps)
    if not reach < MAX_REACH:
        raise InputError(
            f"speed, dt, steps: a future would walk {reach:.3g} m, more than {MAX_REACH:.0e} m (metres per second "
            "of people, and seconds?)"
        )
    if within not in WITHIN:
        raise InputError(f"within: one of {', '.join(WITHIN)}, got {within!r}")
    if walls not in WALLS:
        raise InputError(f"walls: one of {', '.join(WALLS)}, got {walls!r}")


def constant_velocity(start, speed, heading, steps: int, dt: float) -> np.ndarray:
    """(people, 1, steps, 2) the constant-velocity futures: the reference every map must beat."""
    people = np.shape(start)[0] if np.ndim(start) == 2 else -1
    check_rollout_args(people, start, speed, heading, steps, 1, dt, 0.0, "uniform", "none", 1)
    check_memory(8.0 * people * steps * 2, f"steps: {people:,} people x {steps:,} steps")
    start, speed, heading = (np.asarray(a, np.float64) for a in (start, speed, heading))
    t = dt * np.arange(1, steps + 1)
    v = speed[:, None] * np.stack([np.cos(heading), np.sin(heading)], -1)
    return start[:, None, None, :] + t[None, None, :, None] * v[:, None, None, :]
