"""Occupancy windows around cells: the network's input, and training pairs."""

from __future__ import annotations

import numpy as np

from bff_jax._checks import check_counts, real_array, scalar, whole
from bff_jax._system import check_memory
from bff_jax.errors import InputError
from bff_jax.grid import MAX_COORDINATE, Grid, check_grid
from bff_jax.io.maps import OccupancyMap, check_occupancy

MAX_SCALE = 100_000  # map pixels per window pixel at most


def window_scale(input_resolution: float, map_resolution: float) -> int:
    """s = input resolution / map resolution, which must be a whole number."""
    input_resolution = scalar(input_resolution, "input_resolution", lambda v: v > 0, "positive metres per pixel")
    map_resolution = scalar(map_resolution, "map_resolution", lambda v: v > 0, "positive metres per pixel")
    s = input_resolution / map_resolution
    if not s < MAX_SCALE:
        raise InputError(f"input resolution {input_resolution:g} m/px is {s:.3g} map pixels of {map_resolution:g} m")
    if s < 1 - 1e-6 or abs(s - round(s)) > 1e-6:
        raise InputError(
            f"input resolution {input_resolution} m/px must be a whole multiple of the map resolution "
            f"{map_resolution} m/px (ratio {s:.4g})"
        )
    return int(round(s))


def window_scales(input_resolution: float, map_resolution: float, multiples=(1,)) -> int | tuple[int, ...]:
    """`window_scale`, or for a multi-scale network (`NetConfig.scales` other than (1,)) one scale per channel."""
    base = window_scale(input_resolution, map_resolution)
    try:
        multiples = tuple(multiples)
    except TypeError:
        raise InputError(f"multiples: whole numbers >= 1, one per scale, got {multiples!r:.60}") from None
    if not multiples or any(not whole(m, 1) for m in multiples):
        raise InputError(f"multiples: whole numbers >= 1, one per scale, got {multiples!r:.60}")
    return base if multiples == (1,) else tuple(base * m for m in multiples)


def occupancy_values(occupancy: OccupancyMap, unknown: float = 1.0) -> np.ndarray:
    """(rows, cols) float32: 1 occupied, 0 free, `unknown` (0..1) for unknown pixels."""
    check_occupancy(occupancy)
    unknown = scalar(unknown, "unknown", lambda v: 0 <= v <= 1, "the value of unknown map pixels, from 0 to 1")
    return np.where(occupancy.occupied, 1.0, np.where(occupancy.unknown, unknown, 0.0)).astype(np.float32)


INPUTS = ("occupancy", "unknown", "walls")  # the map layers a window can stack (`NetConfig.inputs`)
WALL_RANGE = 4.0  # metres: the "walls" layer is the distance to the nearest occupied pixel, capped here, / it


def map_layers(occupancy: OccupancyMap, unknown: float = 1.0, inputs=("occupancy",)) -> list[tuple[np.ndarray, float]]:
    """One (rows, cols) float32 layer per entry of `inputs`, each with the value it takes outside the map.

    "occupancy" is `occupancy_values` (outside: free); "unknown" is 1 on the map's unknown pixels, else 0
    (outside: 0); "walls" is the distance from each pixel to the nearest occupied pixel (unknown ones are
    not walls), in metres, capped at WALL_RANGE and divided by it (outside: 1).
    """
    if isinstance(inputs, (str, bytes)):
        raise InputError(f"inputs: a sequence of map layer names, got the string {inputs!r}")
    bad = [name for name in inputs if name not in INPUTS]
    if bad or not inputs:
        raise InputError(f"inputs: map layers among {', '.join(INPUTS)}, got {', '.join(map(str, inputs)) or 'none'}")
    values = occupancy_values(occupancy, unknown)
    layers = []
    for name in inputs:
        if name == "occupancy":
            layers.append((values, 0.0))
        elif name == "unknown":
            layers.append((occupancy.unknown.astype(np.float32), 0.0))
        else:
            layers.append((_wall_distance(occupancy.occupied, occupancy.resolution), 1.0))
    return layers


def _wall_distance(walls: np.ndarray, resolution: float) -> np.ndarray:
    from scipy import ndimage  # imported here so that `import bff_jax.prior.windows` does not load scipy

    if not walls.any():
        return np.ones(walls.shape, np.float32)
    metres = ndimage.distance_transform_edt(~walls) * resolution
    return (np.minimum(metres, WALL_RANGE) / WALL_RANGE).astype(np.float32)


def windows_at(
    occupancy: OccupancyMap,
    x,
    y,
    scale: int | tuple[int, ...],
    size: int = 64,
    unknown: float = 1.0,
    inputs: tuple[str, ...] = ("occupancy",),
) -> np.ndarray:
    """Occupancy windows centred on world points.

    With a tuple of scales, the windows of each scale are stacked as channels
    (channels j * len(inputs) onwards are exactly the single-scale windows at
    scale[j]); within a scale, one channel per map layer of `inputs`
    (`map_layers`).

    Each window is a crop of (size * scale)^2 map pixels centred on (x, y),
    box-filtered (antialiased) down to size x size; outside the map counts as
    free (far from walls, in the walls layer). Rows run bottom-up like `OccupancyMap.values`, so the
    window's pixel (size // 2, size // 2) covers [x, x + scale * res) x [y, y + scale * res).

    Args:
      occupancy: the map.
      x, y: (n,) metres.
      scale: map pixels per window pixel (see `window_scale`).
      size: window side in pixels.
      unknown: value of unknown map pixels in the occupancy layer.
      inputs: the map layers, "occupancy" (the paper's only one), "unknown", "walls".

    Returns:
      (n, size, size, len(inputs)) float32 in [0, 1], or (n, size, size, len(scale) * len(inputs)).
    """
    check_occupancy(occupancy, "windows_at: occupancy")
    x = np.atleast_1d(real_array(x, "windows_at: x", finite=False))
    y = np.atleast_1d(real_array(y, "windows_at: y", finite=False))
    scales = scale if isinstance(scale, tuple) else (scale,)
    if not scales or any(not whole(s, 1) for s in scales):
        raise InputError(f"windows_at: scale: whole numbers of map pixels >= 1, got {scale!r:.60}")
    if not whole(size, 1, 4096):
        raise InputError(f"windows_at: size: a whole number of pixels from 1 to 4096, got {size!r:.60}")
    if x.shape != y.shape or x.ndim != 1:
        raise InputError(f"windows_at: x and y must be 1-D of equal length, got {x.shape} and {y.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise InputError("windows_at: x and y must be finite")
    if np.abs(x).max(initial=0) >= MAX_COORDINATE or np.abs(y).max(initial=0) >= MAX_COORDINATE:
        raise InputError(f"windows_at: x and y must lie within {MAX_COORDINATE:.0e} m")
    layers = map_layers(occupancy, unknown, inputs)
    for s in scales:
        check_window_memory(occupancy, x.size, size, int(s), len(layers))
    return np.concatenate(
        [_cut(values, outside, occupancy, x, y, int(s), size) for s in scales for values, outside in layers], axis=-1
    )


def _cut(values: np.ndarray, outside: float, occupancy: OccupancyMap, x, y, scale: int, size: int) -> np.ndarray:
    """(n, size, size, 1) box-filtered crops of one map layer (`windows_at`)."""
    span = size * scale
    res = occupancy.resolution
    ox, oy = occupancy.origin
    # Top-left (lowest row, col) map pixel of each crop, in map pixels.
    # Pixel size // 2 starts at the map pixel edge nearest (x, y), ties upwards (np.round's ties to even would
    # shift every other point of a row by a pixel).
    col0 = np.floor((x - ox) / res - (size // 2) * scale + 0.5).astype(np.int64)
    row0 = np.floor((y - oy) / res - (size // 2) * scale + 0.5).astype(np.int64)
    pad = span + scale
    padded = np.pad(values, pad, constant_values=outside)
    out = np.empty((x.size, size, size, 1), np.float32)
    col0 = np.clip(col0 + pad, 0, padded.shape[1] - span)
    row0 = np.clip(row0 + pad, 0, padded.shape[0] - span)
    # Box-filter the map once per phase (start mod scale) instead of once per window.
    for pr in np.unique(row0 % scale):
        for pc in np.unique(col0 % scale):
            sel = np.flatnonzero((row0 % scale == pr) & (col0 % scale == pc))
            if sel.size == 0:
                continue
            sub = padded[pr:, pc:]
            h, w = sub.shape[0] // scale, sub.shape[1] // scale
            coarse = sub[: h * scale, : w * scale].reshape(h, scale, w, scale).mean(axis=(1, 3))
            r = (row0[sel] - pr) // scale
            c = (col0[sel] - pc) // scale
            idx = np.arange(size)
            out[sel, :, :, 0] = coarse[r[:, None, None] + idx[None, :, None], c[:, None, None] + idx[None, None, :]]
    return out


def check_window_memory(occupancy: OccupancyMap, n: int, size: int, scale: int, layers: int = 1) -> None:
    """InputError, with the figure, when `n` windows of `size` px at `scale` map pixels would need more than
    half the available memory.

    The map is padded by a window's span on every side and box-filtered once
    per crop phase, so the float32 arrays are the padded map, one coarse copy
    of it and the windows themselves.
    """
    rows, cols = occupancy.grid.shape
    pad = 2.0 * (size * scale + scale)  # floats: an absurd scale must give a figure, not an overflow
    padded = (rows + pad) * (cols + pad) * 4
    needed = (2 * padded + float(n) * size * size * 4) * layers
    check_memory(
        needed,
        f"windows of {size} px at {scale} map pixels each ({size * scale * occupancy.resolution:g} m) over a "
        f"{rows} x {cols} px map",
        "use a coarser input resolution or crop the map",
    )


def training_pairs(
    occupancy: OccupancyMap,
    grid: Grid,
    counts,
    scale: int | tuple[int, ...],
    size: int = 64,
    min_count: int = 1,
    unknown: float = 1.0,
    inputs: tuple[str, ...] = ("occupancy",),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(window, target) for every grid cell with at least `min_count` observations.

    Args:
      occupancy: the map the windows come from.
      grid: the floor field's cells (e.g. 1 m).
      counts: (rows, cols, k) transition counts on `grid`.
      inputs: the windows' map layers (`windows_at`).

    Returns:
      windows (n, size, size, channels) float32 (per scale, one channel per map layer),
      targets (n, k) float32 floor-field distributions, cells (n, 2) int (row, col).
    """
    check_occupancy(occupancy)
    check_grid(grid)
    check_counts(counts)
    counts = np.asarray(counts)
    if counts.ndim != 3 or counts.shape[:2] != grid.shape:
        raise InputError(f"counts: expected shape {(*grid.shape, 'k')}, got {counts.shape}")
    if not whole(min_count, 0):
        raise InputError(f"min_count: a whole number of observations >= 0, got {min_count!r:.60}")
    n = counts.sum(axis=-1)
    rows, cols = np.nonzero(n >= max(1, min_count))
    if rows.size == 0:
        raise InputError(f"training_pairs: no cell has at least {max(1, min_count)} observations")
    cx, cy = grid.cell_centres()
    windows = windows_at(occupancy, cx[rows, cols], cy[rows, cols], scale, size, unknown, inputs)
    targets = (counts[rows, cols] / n[rows, cols, None]).astype(np.float32)
    return windows, targets, np.stack([rows, cols], axis=1)
