"""The metric grid of a map of dynamics: world metres to (row, col) cells."""

from __future__ import annotations

import dataclasses
import decimal
import math
import numbers

import jax
import jax.numpy as jnp
import numpy as np

from bff_jax._checks import _shown, is_traced
from bff_jax.errors import InputError

MAX_GRID_CELLS = 100_000_000  # 3.2 GB of float32 per (rows, cols, 8) array: far beyond any building at 1 m


def _finite(value) -> bool:
    """Whether a real number is finite in float64 (a 400-digit int is not)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _is_real(v) -> bool:
    """A real number, Python's, NumPy's (np.float32 and 0-d arrays included) or a Decimal, not a bool."""
    if isinstance(v, np.ndarray) and v.ndim == 0:
        v = v[()]
    real = isinstance(v, (numbers.Real, np.floating, np.integer, decimal.Decimal))
    return real and not isinstance(v, (bool, np.bool_))


MAX_COORDINATE = 1e9  # metres from 0 a grid may reach: far past any UTM zone, still centimetres in float64
CELL_ULPS = 2**20  # a cell at least this many rounding errors of its coordinates wide: its edges are exact enough
EDGE_ULPS = 4  # a point this many rounding errors from a cell edge is on it


def cell_floor(v, origin: float, resolution: float):
    """floor((v - origin) / resolution) as a float array, a point on an edge counted in the cell above it.

    A coordinate written as an edge (y = 13.95 on a grid from 6.95 at 0.05 m) is
    rarely one in binary; within `EDGE_ULPS` rounding errors of the array's
    dtype at the inputs' magnitude, (v - origin) / resolution is taken as the
    whole number it is near, so the cell does not depend on how the
    subtraction rounded. Works on NumPy arrays and on traced JAX arrays.
    `Grid.cell_index` widens concrete inputs to float64 first (exactly): a
    float32 coordinate counts at its exact binary value.
    """
    xp = np if isinstance(v, np.ndarray) else jnp
    q = (v - origin) / resolution
    nearest = xp.round(q)
    eps = xp.finfo(q.dtype).eps
    slack = EDGE_ULPS * eps * ((xp.abs(v) + abs(origin)) / resolution + xp.abs(q))
    return xp.where(xp.abs(q - nearest) <= slack, nearest, xp.floor(q))


@dataclasses.dataclass(frozen=True)
class Grid:
    """A regular grid of square cells, rows counted bottom-up.

    Cell (row, col) covers x in [ox + col * res, ox + (col + 1) * res) and
    y in [oy + row * res, oy + (row + 1) * res), so row 0 is the lowest y; a
    point on an edge (to rounding, `cell_floor`) is in the cell above it.

    Attributes:
      origin: (ox, oy), world position in metres of the grid's lower-left corner.
      resolution: cell side in metres.
      shape: (rows, cols).
    """

    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]

    def __post_init__(self):
        for name in ("origin", "shape"):
            if isinstance(getattr(self, name), (set, frozenset, dict)):
                raise InputError(
                    f"Grid: {name} must be an ordered pair (a tuple), got a {type(getattr(self, name)).__name__}"
                )
        values = (
            *np.ravel(np.asarray(self.origin, dtype=object)),
            self.resolution,
            *np.ravel(np.asarray(self.shape, dtype=object)),
        )
        if any(isinstance(v, (bool, np.bool_)) for v in values):
            raise InputError(f"Grid: origin, resolution and shape are numbers, not bools: {_shown(values)}")
        try:
            origin = tuple(float(v) for v in self.origin)
            resolution = float(self.resolution)
            if any(isinstance(v, (bool, str)) or not float(v).is_integer() for v in self.shape):
                raise InputError(f"shape must be whole numbers of cells, got {_shown(self.shape)}")
            shape = tuple(int(v) for v in self.shape)
        except (TypeError, ValueError, OverflowError) as err:
            raise InputError(f"Grid: origin, resolution and shape must be finite numbers: {err}") from None
        if len(origin) != 2 or not all(math.isfinite(v) for v in origin):
            raise InputError(f"Grid: origin must be two finite numbers (x, y) in metres, got {_shown(self.origin)}")
        if not (math.isfinite(resolution) and resolution > 0):
            raise InputError(f"Grid: resolution must be a positive number of metres, got {_shown(self.resolution)}")
        if len(shape) != 2 or min(shape) < 1:
            raise InputError(f"Grid: shape must be two positive integers (rows, cols), got {_shown(self.shape)}")
        if shape[0] * shape[1] > MAX_GRID_CELLS:
            raise InputError(
                f"Grid: {shape[0]:.3g} x {shape[1]:.3g} cells, more than the {MAX_GRID_CELLS:,} allowed"
                if max(shape) > MAX_GRID_CELLS
                else f"Grid: {shape[0]:,} x {shape[1]:,} cells, more than the {MAX_GRID_CELLS:,} allowed"
            )
        if any(isinstance(v, (str, bytes)) for v in (*self.origin, self.resolution)):
            raise InputError(f"Grid: origin and resolution must be numbers, got {self.origin!r}, {self.resolution!r}")
        far = max(abs(v) + resolution * n for v, n in zip(origin, shape[::-1]))
        if not far < MAX_COORDINATE:
            raise InputError(f"Grid: its far corner lies {far:.10g} m out, beyond the {MAX_COORDINATE:.0e} m allowed")
        if resolution < CELL_ULPS * math.ulp(far):
            raise InputError(
                f"Grid: cells of {resolution:g} m at {far:.3g} m from 0 are too small for float64 to place their "
                f"edges (it rounds by {math.ulp(far):.3g} m there; cells need {CELL_ULPS * math.ulp(far):.3g} m): "
                "another origin, or metres?"
            )
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "resolution", resolution)
        object.__setattr__(self, "shape", shape)

    @classmethod
    def covering(cls, x_min: float, y_min: float, x_max: float, y_max: float, resolution: float) -> Grid:
        """The smallest grid with origin (x_min, y_min) whose cells cover the box [x_min, x_max) x [y_min, y_max).

        ValueError for an empty box, a resolution that is not a positive
        number, or a grid of more than MAX_GRID_CELLS cells.
        """
        box = (x_min, y_min, x_max, y_max)
        if not all(_is_real(v) and _finite(v) for v in (*box, resolution)):
            raise InputError(
                f"Grid.covering: box {_shown(box)} and resolution {_shown(resolution)} must be finite numbers"
            )
        x_min, y_min, x_max, y_max, resolution = (float(v) for v in (*box, resolution))
        if resolution <= 0:
            raise InputError(f"Grid.covering: resolution must be a positive number of metres, got {resolution!r}")
        if not (x_min < x_max and y_min < y_max):
            raise InputError(
                f"Grid.covering: the box from ({x_min:g}, {y_min:g}) to ({x_max:g}, {y_max:g}) is empty "
                "(the origin must lie below and left of the far corner)"
            )
        rows, cols = (y_max - y_min) / resolution, (x_max - x_min) / resolution
        if rows * cols > MAX_GRID_CELLS:
            raise InputError(
                f"Grid.covering: {rows:.3g} x {cols:.3g} cells of {resolution:g} m is more than the "
                f"{MAX_GRID_CELLS:,} cells a grid may have; use larger cells"
            )
        # A far side that is an edge to rounding (0.07 / 0.01 = 7.000000000000001) ends the grid there.
        sides = []
        for n, lo, hi in ((rows, y_min, y_max), (cols, x_min, x_max)):
            slack = EDGE_ULPS * np.finfo(np.float64).eps * ((abs(lo) + abs(hi)) / resolution + n)
            sides.append(max(1, round(n) if abs(n - round(n)) <= slack else math.ceil(n)))
        return cls((x_min, y_min), resolution, (sides[0], sides[1]))

    @property
    def n_cells(self) -> int:
        return self.shape[0] * self.shape[1]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) in metres, as matplotlib's `extent`."""
        ox, oy = self.origin
        rows, cols = self.shape
        return ox, ox + cols * self.resolution, oy, oy + rows * self.resolution

    def describe(self) -> str:
        """The grid's span for a message: "x -58.9 to -14.9, y -30.75 to -0.75 m"."""
        x0, x1, y0, y1 = self.extent
        return f"x {x0:.6g} to {x1:.6g}, y {y0:.6g} to {y1:.6g} m"

    def cells(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Unclipped int64 (row, col) of world points (NumPy, computed in float64), by `cell_floor`.

        Args:
          x, y: (...) metres, any real dtype (float32 is widened exactly first).
        """
        kinds = [np.asarray(v).dtype for v in (x, y)]
        if not all(np.issubdtype(d, np.integer) or np.issubdtype(d, np.floating) for d in kinds):
            raise InputError(f"x, y: must be real numbers of metres, got {kinds[0]} and {kinds[1]}")
        x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
        if x.shape != y.shape:
            raise InputError(f"x, y: must have one shape, got {x.shape} and {y.shape}")
        with np.errstate(over="ignore", invalid="ignore"):  # 1e308 m: a cell past float64, far off the grid
            row = cell_floor(y, self.origin[1], self.resolution)
            col = cell_floor(x, self.origin[0], self.resolution)
        far = 2.0**62  # a NaN point is off the grid too
        return tuple(np.clip(np.nan_to_num(a, nan=-far), -far, far).astype(np.int64) for a in (row, col))

    def cell_index(self, x, y):
        """Cells of world points: the one convention every function that maps points to cells uses.

        Args:
          x, y: (...) metres.

        Returns:
          (row, col, inside): int32 (...) indices and a bool (...) mask of the
          points inside the grid; indices of outside points are clipped into
          range, so mask them before use.
        """
        rows, cols = self.shape
        if is_traced(x, y):  # inside a caller's jit the caller's dtype rules
            row = cell_floor(jnp.asarray(y), self.origin[1], self.resolution)
            col = cell_floor(jnp.asarray(x), self.origin[0], self.resolution)
            inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
            return jnp.clip(row, 0, rows - 1).astype(jnp.int32), jnp.clip(col, 0, cols - 1).astype(jnp.int32), inside
        row, col = self.cells(x, y)  # in float64 and int64: far origins (UTM) and long sides lose nothing
        inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
        cells = np.clip(row, 0, rows - 1).astype(np.int32), np.clip(col, 0, cols - 1).astype(np.int32), inside
        if isinstance(x, jax.Array):  # points already placed on devices (sharded) keep their placement
            return tuple(jax.device_put(a, x.sharding) for a in cells)
        return tuple(jnp.asarray(a) for a in cells)

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) of every cell centre, each (rows, cols) float64 metres."""
        rows, cols = self.shape
        ox, oy = self.origin
        xs = ox + (np.arange(cols) + 0.5) * self.resolution
        ys = oy + (np.arange(rows) + 0.5) * self.resolution
        cx, cy = np.meshgrid(xs, ys)
        return cx, cy

    def to_dict(self) -> dict:
        return {"origin": list(self.origin), "resolution": self.resolution, "shape": list(self.shape)}


def check_grid(grid) -> None:
    """InputError unless `grid` is a `Grid` (the one check every function taking a grid makes)."""
    if not isinstance(grid, Grid):
        raise InputError(f"grid: expected a bff_jax.Grid, got {type(grid).__name__}")
