"""CLiFF-maps as direction probabilities on a grid, and maps of direction probabilities as CLiFF-maps.

A CLiFF-map component's angle marginal is a wrapped normal (mean angle,
variance cov11); its mass in direction bin i (centred at i 2pi/k, half-width
pi/k) is the normal CDF difference summed over the wraps of the circle.
A location's mixture weights are normalised before they are summed, since
the files' weights do not always add up to 1.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr

from bff_jax._checks import check_k, check_model, check_points, is_traced, real_array, scalar
from bff_jax.defaults import DEFAULT_ANGLE_SIGMA as DEFAULT_ANGLE_SIGMA
from bff_jax.defaults import DEFAULT_SPEED as DEFAULT_SPEED
from bff_jax.defaults import DEFAULT_SPEED_SIGMA as DEFAULT_SPEED_SIGMA
from bff_jax.defaults import MAX_SPEED
from bff_jax.defaults import RADIUS_OF_SPACING as RADIUS_OF_SPACING
from bff_jax.directions import bin_centres, direction_bins
from bff_jax.errors import InputError
from bff_jax.grid import Grid, check_grid
from bff_jax.likelihood import LikelihoodReport, Missing, _combine
from bff_jax.scores import check_missing

# Wraps of the circle summed on each side: with sigma capped at UNIFORM_SIGMA the normal's mass beyond
# WRAPS turns (9 x 2pi = 56 rad, over 9 sigma) is below 1e-19.
WRAPS = 9
# From this sigma on a wrapped normal is uniform to within exp(-sigma^2 / 2) = 1.5e-8 (its first Fourier
# coefficient): those components are taken as uniform.
UNIFORM_SIGMA = 6.0
_MIN_SIGMA = 1e-9  # a zero variance is a point mass: kept finite so the CDF differences stay defined
_TIE_M = 1e-9  # locations this much farther than the nearest are as near (or _TIE_ULPS float64 ulps of the
_TIE_ULPS = 1024  # coordinates, 1e-6 m at a UTM northing of 5e6, if more)
_TIES_CHECKED = 8  # the nearest locations looked at for ties


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True, eq=False)
class CliffMap:
    """Mixture components per location, padded to the largest mixture: a pytree.

    Attributes:
      xy: (L, 2) float64 positions of the locations, metres.
      angle: (L, M) mean motion angle of each component, radians.
      speed: (L, M) mean speed, m/s.
      cov: (L, M, 2, 2) covariance over (angle, speed).
      weight: (L, M) mixture weights as stored (not normalised); 0 pads the
        mixtures of locations with fewer than M components, and a location
        without components (the XML allows them) has only zeros.
      motion_ratio: (L,) the file's share of moving observations (1 where the format has none).
      observation_ratio: (L,) the file's share of observations (NaN where the format has none).
    """

    xy: np.ndarray
    angle: np.ndarray
    speed: np.ndarray
    cov: np.ndarray
    weight: np.ndarray
    motion_ratio: np.ndarray
    observation_ratio: np.ndarray

    @property
    def n_locations(self) -> int:
        return int(self.xy.shape[0])

    @property
    def n_components(self) -> int:
        """Components with a weight above 0 (padding excluded)."""
        return int(np.count_nonzero(np.asarray(self.weight) > 0))

    @classmethod
    def from_components(cls, components: list[list[tuple]], xy, motion_ratio=None, observation_ratio=None) -> CliffMap:
        """A map from per-location lists of (angle, speed, cov 2x2, weight); ratios default to 1 and NaN."""
        if not isinstance(components, (list, tuple)) or not all(isinstance(c, (list, tuple)) for c in components):
            raise InputError("components: a list with one list of (angle, speed, 2x2 cov, weight) per location")
        n = len(components)
        m = max([len(c) for c in components] + [1])
        angle, speed, weight = np.zeros((n, m)), np.zeros((n, m)), np.zeros((n, m))
        cov = np.tile(np.eye(2), (n, m, 1, 1))
        for i, mixture in enumerate(components):
            for j, component in enumerate(mixture):
                if not isinstance(component, (tuple, list)) or len(component) != 4:
                    raise InputError(f"components[{i}][{j}]: expected (angle, speed, 2x2 cov, weight)")
                a, s, c, w = component
                angle[i, j], speed[i, j], weight[i, j] = (scalar(v, f"components[{i}][{j}]") for v in (a, s, w))
                cov[i, j] = real_array(c, f"components[{i}][{j}] cov", (2, 2))
        ones, nans = np.ones(n), np.full(n, np.nan)
        cliff = cls(
            real_array(xy, "xy", (n, 2)),
            angle,
            speed,
            cov,
            weight,
            ones if motion_ratio is None else real_array(motion_ratio, "motion_ratio", (n,)),
            nans
            if observation_ratio is None
            else real_array(observation_ratio, "observation_ratio", (n,), finite=False),
        )
        check_cliff(cliff, "components")
        return cliff


MAX_LOCATION = 1e15  # metres from 0: float64 still places a location to 0.125 m there; past it, distances overflow
MAX_RADIANS = 2 * math.pi + 1e-3  # a mean angle's magnitude at most (the files' rounding, no more)
MAX_CORRELATION = 1.005  # files round to 5 digits: correlations up to 1.00004 in the shared ones


def check_cliff(cliff, name: str = "cliff", files: bool = False) -> None:
    """InputError unless `cliff` is a CliffMap whose arrays fit together and hold a map: finite values, speeds,
    variances and weights >= 0 with some weight above 0, covariances symmetric and positive semi-definite (to
    the files' rounding), ratios in 0..1 or NaN, one location a position; with `files`, also what the readers
    require: mean angles within +-2 pi (radians)."""
    if not isinstance(cliff, CliffMap):
        raise InputError(f"{name}: expected a bff_jax.cliff_maps.CliffMap, got {type(cliff).__name__}")
    arrays = {f: np.asarray(getattr(cliff, f)) for f in ("xy", "angle", "speed", "cov", "weight")}
    if any(np.iscomplexobj(a) or not np.issubdtype(a.dtype, np.number) for a in arrays.values()):
        raise InputError(f"{name}: every field must hold real numbers")
    n = arrays["xy"].shape[0] if arrays["xy"].ndim == 2 and arrays["xy"].shape[1] == 2 else -1
    m = arrays["weight"].shape[1] if arrays["weight"].ndim == 2 else -1
    shapes = {"xy": (n, 2), "angle": (n, m), "speed": (n, m), "cov": (n, m, 2, 2), "weight": (n, m)}
    shapes |= {"motion_ratio": (n,), "observation_ratio": (n,)}
    if n == 0 or m == 0:
        raise InputError(f"{name}: no {'location' if n == 0 else 'component'}: a map needs at least one of each")
    for field, shape in shapes.items():
        if n < 1 or m < 1 or np.shape(getattr(cliff, field)) != shape:
            raise InputError(
                f"{name}: {field} must be {shape} for {n} locations of up to {m} components, got "
                f"{np.shape(getattr(cliff, field))}"
            )
    for field, a in arrays.items():
        if not np.isfinite(a.astype(np.float64)).all():
            raise InputError(f"{name}: {field} holds values that are not finite numbers")
    if np.abs(arrays["xy"].astype(np.float64)).max() >= MAX_LOCATION:
        raise InputError(f"{name}: a location lies {np.abs(arrays['xy']).max():.3g} m out, past {MAX_LOCATION:.0e} m")
    _, first, seen = np.unique(arrays["xy"].astype(np.float64), axis=0, return_index=True, return_counts=True)
    if (seen > 1).any():
        i = int(first[np.argmax(seen > 1)])
        raise InputError(
            f"{name}: {int((seen > 1).sum()):,} positions hold more than one location (e.g. location {i} at "
            f"{arrays['xy'][i][0]:g}, {arrays['xy'][i][1]:g}): a location's components belong in one mixture"
        )
    angle, speed, cov, weight = (arrays[f].astype(np.float64) for f in ("angle", "speed", "cov", "weight"))
    if files and (np.abs(angle) > MAX_RADIANS).any():
        raise InputError(f"{name}: a mean angle of {np.abs(angle).max():g} is beyond +-2 pi: radians (degrees?)")
    for field, a in (("speed", speed), ("weight", weight), ("cov11", cov[..., 0, 0]), ("cov22", cov[..., 1, 1])):
        if (a < 0).any():
            raise InputError(f"{name}: {field} holds negative values (min {a.min():g})")
    if not (weight > 0).any():
        raise InputError(f"{name}: no component has a weight above 0: the map models no motion")
    with np.errstate(over="ignore"):  # variances of 1e200: their products are inf, and still a covariance
        _check_covariances(cov, name)
    for field in ("motion_ratio", "observation_ratio"):
        r = real_array(getattr(cliff, field), f"{name}: {field}", finite=False)
        if ((r < 0) | (r > 1) | np.isinf(r)).any():
            raise InputError(f"{name}: {field} must lie in 0..1 (or be NaN: not in the file)")


def _check_covariances(cov: np.ndarray, name: str) -> None:
    if not np.allclose(cov[..., 0, 1], cov[..., 1, 0], rtol=1e-6, atol=1e-9):
        raise InputError(f"{name}: a covariance is not symmetric (cov12 differs from cov21)")
    if (cov[..., 0, 1] ** 2 > MAX_CORRELATION**2 * cov[..., 0, 0] * cov[..., 1, 1] + 1e-12).any():
        raise InputError(f"{name}: a covariance is not positive semi-definite (a correlation beyond +-1)")


def wrapped_normal_bins(mean, variance, k: int = 8):
    """The mass of a wrapped normal in each of k direction bins, jit-compiled.

    Args:
      mean: (...) mean angles, radians.
      variance: (...) angle variances, rad^2 (>= 0; 0 is a point mass; at or
        past UNIFORM_SIGMA**2 the bins are uniform).
      k: number of bins (static).

    Returns:
      (..., k) probabilities summing to 1. Concrete inputs are checked
      (finite real means, variances >= 0); traced ones are not.
    """
    k = check_k(k)
    if not is_traced(mean, variance):
        mean = real_array(mean, "mean")
        variance = real_array(variance, "variance")
        if np.any(variance < 0):
            raise InputError(f"variance: must be >= 0 (rad^2), got min {variance.min():.3g}")
        variance = np.minimum(variance, UNIFORM_SIGMA**2)
        mean = np.mod(mean, 2 * math.pi)  # in float64: a mean past float32's range stays finite
        try:
            np.broadcast_shapes(mean.shape, variance.shape)
        except ValueError:
            raise InputError(f"mean {mean.shape} and variance {variance.shape}: shapes do not broadcast") from None
    return _wrapped_normal_bins(mean, variance, k)


@functools.partial(jax.jit, static_argnames="k")
def _wrapped_normal_bins(mean, variance, k: int):
    mean, variance = jnp.asarray(mean, float), jnp.asarray(variance, float)
    shape = jnp.broadcast_shapes(mean.shape, variance.shape)
    mean, variance = jnp.broadcast_to(mean, shape).ravel(), jnp.broadcast_to(variance, shape).ravel()
    sigma = jnp.maximum(jnp.sqrt(variance), _MIN_SIGMA)[:, None, None]
    half = math.pi / k
    centres = jnp.asarray(bin_centres(k), mean.dtype)[None, :, None]
    shifts = 2 * math.pi * jnp.arange(-WRAPS, WRAPS + 1, dtype=mean.dtype)[None, None, :]
    offset = jnp.mod(mean, 2 * math.pi)[:, None, None]
    lo = (centres - half + shifts - offset) / sigma
    hi = (centres + half + shifts - offset) / sigma
    # Above 0 the difference is taken in the lower tail, where the CDF keeps its precision.
    mass = jnp.where(lo > 0, ndtr(-lo) - ndtr(-hi), ndtr(hi) - ndtr(lo)).sum(-1)
    mass = jnp.where(sigma[:, :, 0] >= UNIFORM_SIGMA, 1.0 / k, mass)
    point = jax.nn.one_hot(direction_bins(mean, k), k, dtype=mass.dtype)  # a point mass: the bin of its angle
    mass = jnp.where((variance == 0)[:, None], point, mass).reshape(*shape, k)
    return mass / mass.sum(-1, keepdims=True)


def bin_leak(angle_sigma: float, k: int = 8) -> float:
    """The mass a component at a bin's centre with angle spread `angle_sigma` puts outside that bin.

    Written as one component per bin, a map read back moves at most this
    much probability in any bin: the round trip's tolerance.
    """
    angle_sigma = scalar(angle_sigma, "angle_sigma", lambda v: v >= 0, "an angle spread >= 0 rad")
    return float(1.0 - wrapped_normal_bins(0.0, min(angle_sigma, UNIFORM_SIGMA) ** 2, check_k(k))[0])


def location_probabilities(cliff: CliffMap, k: int = 8) -> np.ndarray:
    """(L, k) float32 direction probabilities per location; all 0 where a location has no weight."""
    k = check_k(k)
    weight = np.asarray(cliff.weight, np.float64)
    top = weight.max(-1, keepdims=True)
    weight = np.divide(weight, top, out=np.zeros_like(weight), where=top > 0)  # in [0, 1]: sums of 1e308 stay finite
    total = weight.sum(-1, keepdims=True)
    share = np.divide(weight, total, out=np.zeros_like(weight), where=total > 0)
    bins = np.asarray(wrapped_normal_bins(np.asarray(cliff.angle), np.asarray(cliff.cov)[..., 0, 0], k))
    return (share[..., None] * bins).sum(-2).astype(np.float32)


def location_spacing(cliff: CliffMap) -> float:
    """The median distance from a location to its nearest neighbour, metres (1.0 for a single location)."""
    xy = np.unique(np.asarray(cliff.xy, np.float64), axis=0)
    if len(xy) < 2:
        return 1.0
    distances, _ = _kd_tree(xy).query(xy, k=2)
    return float(np.median(distances[:, 1]))


def default_radius(cliff: CliffMap, cell: float | None = None) -> float:
    """`RADIUS_OF_SPACING` times the map's location spacing (0.75 m on a 1 m CLiFF grid), and for cells of
    side `cell` at least half their diagonal (so that a cell holding a location finds one)."""
    radius = RADIUS_OF_SPACING * location_spacing(cliff)
    return radius if cell is None else max(radius, cell * math.sqrt(0.5))


def _check_radius(radius) -> float:
    return scalar(radius, "radius", lambda v: v > 0, "expected a positive number of metres")


def nearest_locations(cliff: CliffMap, x, y, radius: float | None = None) -> np.ndarray:
    """(n,) int64 index of the location nearest each point (x, y); -1 where none lies within `radius` m
    or the nearest has no model.

    Every location is a candidate: one without components (the XML has them)
    is a place the map saw nobody walk, so a point nearest to it has no
    model. Among locations equally near (within 1 nm, or 1 micrometre at
    UTM coordinates, whose cell centres carry rounding: a cell centre
    halfway between four locations of a grid offset by half a cell), one
    with a model wins, then the first in file order. `radius` defaults to
    `default_radius(cliff)`.
    """
    check_cliff(cliff)
    radius = default_radius(cliff) if radius is None else _check_radius(radius)
    x, y = real_array(x, "x"), real_array(y, "y")
    if x.shape != y.shape:
        raise InputError(f"x, y: must have one shape, got {x.shape} and {y.shape}")
    x, y = x.ravel(), y.ravel()
    n_locations = cliff.n_locations
    k = min(_TIES_CHECKED, n_locations)
    tree = _kd_tree(np.asarray(cliff.xy, np.float64))
    distance, index = tree.query(np.column_stack([x, y]), k=k, distance_upper_bound=np.nextafter(radius, np.inf))
    distance, index = distance.reshape(len(x), k), index.reshape(len(x), k)
    xy = np.asarray(cliff.xy, np.float64)
    nearest = xy[np.minimum(index[:, 0], n_locations - 1)]
    scale = np.maximum(np.maximum(np.abs(x), np.abs(y)), np.abs(nearest).max(1))  # each point's own magnitude
    tolerance = np.maximum(_TIE_M, _TIE_ULPS * np.spacing(scale))  # UTM cell centres carry ~1e-9 m of rounding
    tie = np.isfinite(distance) & (distance <= distance[:, :1] + tolerance[:, None])  # beyond the bound: inf
    index = np.where(tie, index, 0)
    has_model = np.asarray(cliff.weight).sum(-1) > 0
    rank = np.where(tie & has_model[index], index, 2 * n_locations)  # the first tied location with a model
    best = rank.min(1)
    return np.where(best < n_locations, best, -1).astype(np.int64)


def _kd_tree(points: np.ndarray):
    """A k-d tree of the points (scipy's, imported here so that `import bff_jax` does not load scipy.spatial)."""
    from scipy.spatial import cKDTree

    return cKDTree(points)


def cliff_to_grid(cliff: CliffMap, grid: Grid, k: int = 8, radius: float | None = None) -> np.ndarray:
    """The map as direction probabilities on `grid`: each cell takes the location nearest its centre.

    Args:
      cliff: the CLiFF-map.
      grid: the cells.
      k: direction bins.
      radius: metres; a cell whose centre has no location this close, or
        whose nearest location has no components, has no model (default
        `default_radius(cliff, grid.resolution)`).

    Returns:
      (rows, cols, k) float32, rows summing to 1, or to 0 where a cell has no model.
    """
    check_grid(grid)
    if not isinstance(cliff, CliffMap):
        raise InputError(f"cliff: expected a CliffMap (io.cliff.read_cliff), got {type(cliff).__name__}")
    cx, cy = grid.cell_centres()
    index = nearest_locations(cliff, cx, cy, default_radius(cliff, grid.resolution) if radius is None else radius)
    probabilities = location_probabilities(cliff, k)
    out = np.where((index >= 0)[:, None], probabilities[np.maximum(index, 0)], 0)
    return out.reshape(*grid.shape, k).astype(np.float32)


def cliff_prior(
    cliff: CliffMap, grid: Grid, k: int = 8, radius: float | None = None, uniform_weight: float = 1e-3
) -> np.ndarray:
    """The map as a BFF prior on `grid`: `cliff_to_grid`, uniform in cells without a model, and mixed with
    uniform at `uniform_weight` so that no direction has probability 0 (alpha can then be fitted).

    Returns (rows, cols, k) float32 rows summing to 1, for `posterior`, `DirichletMap` or `likelihood_curves`.
    """
    uniform_weight = scalar(uniform_weight, "uniform_weight", lambda v: 0 <= v <= 1, "a number from 0 to 1")
    p = cliff_to_grid(cliff, grid, k, radius).astype(np.float64)
    p = np.where(p.sum(-1, keepdims=True) > 0, p, 1.0 / k)
    return ((1 - uniform_weight) * p + uniform_weight / k).astype(np.float32)


def no_cell_modelled(cliff: CliffMap, grid: Grid, radius: float) -> str:
    """Why no cell of `grid` took a location: both extents, for the error of a map of another place or frame."""
    x0, x1, y0, y1 = grid.extent
    lx, ly = np.asarray(cliff.xy).T
    return (
        f"no cell centre has a CLiFF location within {radius:g} m (locations: x {lx.min():.10g} to "
        f"{lx.max():.10g}, y {ly.min():.10g} to {ly.max():.10g} m; grid: x {x0:.10g} to {x1:.10g}, y {y0:.10g} to "
        f"{y1:.10g} m); another --origin, or a map of another place?"
    )


def observation_likelihood(
    cliff: CliffMap, x, y, angles, k: int = 8, radius: float | None = None, missing: Missing = "uniform"
) -> LikelihoodReport:
    """The average likelihood of observations when each takes the location nearest itself (not its cell's).

    Observations with no location within `radius` are the report's
    `n_no_model` (`n_outside` is 0: no grid is involved) and count as the
    `missing` policy says.
    """
    check_missing(missing)
    k = check_k(k)
    x, y, angles = check_points(x, y, angles)
    if not np.size(x):
        raise InputError("observation_likelihood: the dataset has no observations")
    index = nearest_locations(cliff, x, y, radius)
    probabilities = location_probabilities(cliff, k)
    found = index >= 0
    bins = np.asarray(direction_bins(np.asarray(angles)[found], k))
    numerator = float(probabilities[index[found], bins].astype(np.float64).sum())
    n, n_missing = int(np.size(x)), int(np.count_nonzero(~found))
    return LikelihoodReport(_combine(numerator, n_missing, n, missing, k), n, 0, n_missing, missing)


def cliff_from_probabilities(
    probabilities,
    grid: Grid,
    speed=DEFAULT_SPEED,
    angle_sigma: float = DEFAULT_ANGLE_SIGMA,
    speed_sigma: float = DEFAULT_SPEED_SIGMA,
    evidence=None,
    cells=None,
) -> CliffMap:
    """A map of direction probabilities as a CLiFF-map: a location at every cell centre, a component per bin.

    Component i of a cell has the bin's probability as weight, the bin centre
    as mean angle, covariance diag(angle_sigma^2, speed_sigma^2) and mean
    speed `speed`. Cells without a model (rows summing to 0) and cells left
    out by `cells` become locations without components (the CSV writes none).

    Args:
      probabilities: (rows, cols, k) rows summing to 1 or 0.
      grid: their cells.
      speed: m/s, a number or (rows, cols, k) per cell and bin.
      angle_sigma, speed_sigma: the components' spreads (rad, m/s), > 0.
      evidence: (rows, cols) how much each cell's distribution rests on (its concentration N + alpha, or
        its observations), written as observation_ratio: the cell's share of the written cells' total, so
        that a client preferring the best-observed nearby location prefers the cell with the most
        evidence; None: an equal share for every written cell.
      cells: (rows, cols) bool, the cells to write (default: every cell with a model).
    """
    check_grid(grid)
    p = real_array(probabilities, "probabilities")
    if p.ndim != 3 or p.shape[:2] != grid.shape:
        raise InputError(f"probabilities: expected shape {(*grid.shape, 'k')}, got {p.shape}")
    check_model(p, "probabilities")
    if not (p.sum(-1) > 0).any():
        raise InputError("probabilities: no cell has a model (every row is 0): the CLiFF-map would model no motion")
    for name, value in (("angle_sigma", angle_sigma), ("speed_sigma", speed_sigma)):
        scalar(value, name, lambda v: 0 < v <= 1e6, "expected a positive number (at most 1e6)")
    if isinstance(speed, (str, bytes)):
        raise InputError(f"speed: a number of m/s or an array of them, got {speed!r:.60}")
    speed = real_array(speed, "speed", finite=False)
    try:
        speeds = np.broadcast_to(speed, p.shape)
    except (TypeError, ValueError):
        raise InputError(f"speed: a number or {p.shape} per cell and bin, got shape {np.shape(speed)}") from None
    if not np.isfinite(speeds).all() or (speeds < 0).any() or (speeds >= MAX_SPEED).any():
        raise InputError(f"speed: expected finite speeds from 0 to below {MAX_SPEED:g} m/s")
    rows, cols, k = p.shape
    cx, cy = grid.cell_centres()
    modelled = p.sum(-1) > 0
    if cells is not None:
        cells = np.asarray(cells)
        if cells.shape != (rows, cols) or cells.dtype != bool:
            raise InputError(
                f"cells: expected a (rows, cols) = {(rows, cols)} bool mask, got {cells.dtype} {cells.shape}"
            )
        modelled &= cells
        p = np.where(modelled[..., None], p, 0.0)
    if evidence is None:
        n = modelled.astype(np.float64)
    else:
        try:
            n = np.broadcast_to(real_array(evidence, "evidence"), (rows, cols))
        except ValueError:
            raise InputError(f"evidence: expected {(rows, cols)} per cell, got shape {np.shape(evidence)}") from None
        if not np.isfinite(n).all() or (n < 0).any():
            raise InputError("evidence: expected finite values >= 0 per cell")
        n = np.where(modelled, n, 0.0)
    n = n / n.max() if n.max() > 0 else n  # shares of 1e308s do not overflow
    share = n / n.sum() if n.sum() > 0 else np.zeros_like(n)
    cov = np.zeros((rows * cols, k, 2, 2))
    cov[..., 0, 0], cov[..., 1, 1] = angle_sigma**2, speed_sigma**2
    return CliffMap(
        np.column_stack([cx.ravel(), cy.ravel()]),
        np.broadcast_to(bin_centres(k), (rows * cols, k)).copy(),
        speeds.reshape(-1, k).copy(),
        cov,
        p.reshape(-1, k),
        np.ones(rows * cols),
        share.ravel(),
    )


def mean_speeds(grid: Grid, x, y, angles, speed, k: int = 8) -> np.ndarray:
    """(rows, cols, k) mean speed of the observations per cell and direction bin, m/s.

    Where a bin has none, the cell's mean; where the cell has none, the mean
    of all observations on the grid. Rows with a non-finite speed are left out.
    ValueError when no observation on the grid has a speed.
    """
    check_grid(grid)
    k = check_k(k)
    x, y, angles = check_points(x, y, angles)
    if np.iscomplexobj(speed):
        raise InputError("speed: complex numbers are not allowed; pass real ones")
    try:
        speed = np.asarray(speed, np.float64)
    except (TypeError, ValueError):
        raise InputError(f"speed: must be real numbers, got {type(speed).__name__}") from None
    if speed.shape != np.shape(x):
        raise InputError(f"speed: expected shape {np.shape(x)}, one per observation, got {speed.shape}")
    row, col, inside = (np.asarray(v) for v in grid.cell_index(x, y))
    if not inside.any():
        raise InputError(f"x, y: none of the {inside.size:,} observations lies on the grid ({grid.describe()})")
    keep = inside & np.isfinite(speed)
    if not keep.any():
        raise InputError("speed: no observation on the grid has a finite speed")
    if speed[keep].min() < 0:
        raise InputError(
            f"speed: {int((speed[keep] < 0).sum()):,} observations below 0 m/s (the slowest {speed[keep].min():.3g}): "
            "a speed is the velocity's magnitude"
        )
    if speed[keep].max() >= MAX_SPEED:
        raise InputError(
            f"speed: {int((speed[keep] >= MAX_SPEED).sum()):,} observations at {MAX_SPEED:g} m/s or more "
            f"(the fastest {speed[keep].max():.3g}): velocities are m/s; another unit?"
        )
    flat = (row * grid.shape[1] + col)[keep] * k + np.asarray(direction_bins(np.asarray(angles)[keep], k))
    size = grid.n_cells * k
    total = np.bincount(flat, speed[keep], size).reshape(*grid.shape, k)
    count = np.bincount(flat, minlength=size).reshape(*grid.shape, k)
    overall = total.sum() / count.sum()
    cell_total, cell_count = total.sum(-1, keepdims=True), count.sum(-1, keepdims=True)
    cell = np.where(cell_count > 0, cell_total / np.maximum(cell_count, 1), overall)
    return np.where(count > 0, total / np.maximum(count, 1), cell)
