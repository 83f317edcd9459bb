"""Prior maps of dynamics: the network applied at every cell centre of a grid."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import jax
import numpy as np

from bff_jax.calibration import blend, check_weight, companion_folder, read_calibration
from bff_jax.defaults import CELLS as CELLS
from bff_jax.defaults import Cells as Cells
from bff_jax.dirichlet import DEFAULT_ALPHA, DirichletMap
from bff_jax.errors import InputError
from bff_jax.grid import Grid, cell_floor, check_grid
from bff_jax.io.maps import OccupancyMap, check_occupancy
from bff_jax.io.model_file import load_model, save_model
from bff_jax.parallel import Mesh, batch_placer
from bff_jax.prior.checkpoints import Which
from bff_jax.prior.inference import batched, cached_predict, jitted_predict, load_variables
from bff_jax.prior.nets import NetConfig, split_output
from bff_jax.prior.windows import window_scale, window_scales, windows_at

_MADE_BY = ("input_resolution", "window_scale")
# A calibrated prior keeps the network's alpha map as it is: the head learnt it for its own prior.
CONCENTRATION_NOTE = "the network's concentration head, for its own prior (not calibrated, not blended)"
CPU_BATCH_PER_DEVICE = 4
OTHER_BATCH_PER_DEVICE = 16


@dataclasses.dataclass(frozen=True)
class PriorMap:
    """A prior map of dynamics with what made it.

    Attributes:
      prior: (rows, cols, k) float32, rows summing to 1.
      grid: its cells.
      input_resolution: metres per network input pixel (of the first channel
        of a multi-scale network, whose `source` lists `input_resolutions`).
      window_scale: map pixels per input pixel (of that channel).
      computed: (rows, cols) bool, cells the network was applied to (the rest
        are uniform).
      source: provenance, e.g. {"checkpoint": ..., "map": ..., "net": {...}}.
      concentration: (rows, cols) float32 alpha map of a network with a concentration head (DEFAULT_ALPHA
        where not computed), or None.
    """

    prior: np.ndarray
    grid: Grid
    input_resolution: float
    window_scale: int
    computed: np.ndarray
    source: dict
    concentration: np.ndarray | None = None

    def save(self, path: str | Path, alpha=None) -> Path:
        """Write it as a `bff_jax.model/2` file: a prior (no counts) with concentration `alpha` (None: the
        concentration map where there is one, else DEFAULT_ALPHA), `cell_computed`, and provenance `source`
        with input_resolution and window_scale. Atomic."""
        provenance = self.source | {"input_resolution": self.input_resolution, "window_scale": self.window_scale}
        if alpha is None:
            alpha = DEFAULT_ALPHA if self.concentration is None else self.concentration
        dirichlet = DirichletMap.create(self.prior, alpha)
        return save_model(path, dirichlet, self.grid, provenance, cells={"computed": self.computed})

    @classmethod
    def load(cls, path: str | Path) -> PriorMap:
        """Read a prior map written by `save` (or by bff_jax 0.2); ValueError naming the file otherwise."""
        model = load_model(path)
        source = dict(model.provenance)
        missing = [name for name in _MADE_BY if name not in source] + (
            ["cell_computed"] if "computed" not in model.cells else []
        )
        if model.kind != "prior" or missing:
            raise InputError(
                f"{path}: not a prior map of the network"
                + (f" (a posterior with {model.n_observations} observations)" if model.kind != "prior" else "")
                + (f" (lacks {', '.join(missing)})" if missing else "")
            )
        input_resolution, scale = (source.pop(name) for name in _MADE_BY)
        source.pop("alpha_default", None)
        prior = np.asarray(model.dirichlet.prior, np.float32)
        alpha = np.asarray(model.dirichlet.alpha, np.float32)
        computed = np.asarray(model.cells["computed"], bool)
        return cls(
            prior, model.grid, float(input_resolution), int(scale), computed, source, alpha if alpha.ndim else None
        )


def free_cells(occupancy: OccupancyMap, grid: Grid) -> np.ndarray:
    """(rows, cols) bool: cells that overlap at least one free map pixel (by area: a pixel larger than the
    cells frees every cell it covers; edges that only touch, to rounding, do not count)."""
    check_occupancy(occupancy)
    check_grid(grid)
    rows, cols = np.nonzero(occupancy.values == 0)
    (ox, oy), pixel = occupancy.grid.origin, occupancy.grid.resolution
    (gx, gy), cell = grid.origin, grid.resolution
    spans = []
    for index, o, g in ((cols, ox, gx), (rows, oy, gy)):
        start = o + index * pixel
        first = cell_floor(start, g, cell).astype(np.int64)
        last = (-cell_floor(-(start + pixel), -g, cell)).astype(np.int64) - 1  # ceil of the far edge, less one
        spans.append((first, np.maximum(last, first)))
    out = np.zeros(grid.shape, bool)
    (c0, c1), (r0, r1) = spans
    for dr in range(int((r1 - r0).max(initial=0)) + 1):
        for dc in range(int((c1 - c0).max(initial=0)) + 1):
            r, c = r0 + dr, c0 + dc
            keep = (r <= r1) & (c <= c1) & (r >= 0) & (r < grid.shape[0]) & (c >= 0) & (c < grid.shape[1])
            out[r[keep], c[keep]] = True
    return out


MOSTLY_OFF_MAP = 0.5  # the share of a grid's cell centres off the map that is warned of


def off_map_share(occupancy: OccupancyMap, cx, cy) -> float:
    """The share of cell centres (cx, cy) outside the map's extent."""
    x0, x1, y0, y1 = occupancy.grid.extent
    return float(np.mean((cx < x0) | (cx > x1) | (cy < y0) | (cy > y1)))


def warn_off_map(occupancy: OccupancyMap, grid: Grid, cx, cy) -> None:
    """A warning where most of the grid lies off the map: those cells' windows see nothing of it."""
    off = off_map_share(occupancy, cx, cy)
    if off >= MOSTLY_OFF_MAP:
        x0, x1, y0, y1 = occupancy.grid.extent
        warnings.warn(
            f"{100 * off:.1f} % of the grid's {grid.n_cells:,} cells lie off the map (x {x0:g} to {x1:g}, "
            f"y {y0:g} to {y1:g} m): their priors see no wall; another frame?",
            stacklevel=3,
        )


MAX_BATCH = 65_536  # windows per inference call at most (each call pads its batch to this size)


def prior_map(
    variables,
    net: NetConfig,
    occupancy: OccupancyMap,
    grid: Grid,
    input_resolution: float,
    cells: Cells = "all",
    batch: int | None = None,
    unknown: float = 1.0,
    progress: bool = False,
    source: dict | None = None,
    mesh: Mesh | None = None,
    temper: float = 0.0,
) -> PriorMap:
    """The network's prior at the centre of each cell of `grid` over `occupancy`.

    One window per cell (not per map pixel), batched jitted inference.

    Args:
      variables: {'params', 'batch_stats'} of a trained network.
      net: its configuration.
      occupancy: any occupancy map; its resolution must divide input_resolution.
      grid: the cells (e.g. the floor field's 1 m grid).
      input_resolution: metres per network input pixel (0.4, 0.8, 1.0 in the paper).
      cells: "all" or "free" (cells with a free map pixel; others get uniform).
      batch: windows per inference call; None is `default_batch(mesh)`.
      mesh: a `bff_jax.parallel.data_mesh()` to split each batch over its
        devices (batch must divide over them).
      temper: the uniform share mixed into each computed cell (`bff_jax.calibration.temper`); 0 leaves
        the network's output as it is.

    A network with a concentration head also gives the map's `concentration`.
    """
    check_occupancy(occupancy)
    check_grid(grid)
    if source is not None and not isinstance(source, dict):
        raise InputError(f"source: a dict of how the map was made, or None, got {type(source).__name__}")
    if cells not in CELLS:
        raise InputError(f"cells: must be one of {', '.join(CELLS)}, got {cells!r}")
    temper = check_weight(temper)
    batch = default_batch(mesh) if batch is None else batch
    if not isinstance(batch, (int, np.integer)) or isinstance(batch, bool) or not 1 <= batch <= MAX_BATCH:
        raise InputError(
            f"batch: windows per inference call, a whole number from 1 to {MAX_BATCH:,}, got {batch!r:.60}"
        )
    scale = window_scale(input_resolution, occupancy.resolution)
    mask = np.ones(grid.shape, bool) if cells == "all" else free_cells(occupancy, grid)
    cx, cy = grid.cell_centres()
    warn_off_map(occupancy, grid, cx, cy)
    rows, cols = np.nonzero(mask)
    predict = jitted_predict(net, mesh) if mesh is not None else cached_predict(net, variables, batch)
    put = batch_placer(mesh, batch=batch)
    scales = window_scales(input_resolution, occupancy.resolution, net.scales)
    windows = windows_at(occupancy, cx[rows, cols], cy[rows, cols], scales, net.window, unknown, net.inputs)
    out = batched(lambda w: predict(variables, put(w)), windows, batch, progress="prior map" if progress else None)
    probs, alpha = split_output(out.reshape(-1, net.outputs), net)
    prior = np.full((*grid.shape, net.k), 1.0 / net.k, np.float32)
    concentration = None if alpha is None else np.full(grid.shape, DEFAULT_ALPHA, np.float32)
    if concentration is not None:
        concentration[rows, cols] = alpha
    if rows.size:
        # Renormalise in float64: softmax outputs sum to 1 only to float32 rounding.
        p = probs.astype(np.float64)
        prior[rows, cols] = (1.0 - temper) * p / p.sum(axis=-1, keepdims=True) + temper / net.k
    src = {"net": net.to_dict(), "cells": cells, "unknown": unknown} | (source or {})
    if temper > 0:
        src["temper"] = temper
    if concentration is not None:
        src["concentration"] = CONCENTRATION_NOTE
    if len(net.scales) > 1:
        src["input_resolutions"] = [float(input_resolution) * m for m in net.scales]
    return PriorMap(prior, grid, float(input_resolution), scale, mask, src, concentration)


def default_batch(mesh: Mesh | None = None) -> int:
    """Windows per inference call: 4 per device on CPU, 16 per device on other backends.

    On the 2-core CPU machine, interleaved in one process, batch 4 ran at 111
    to 124 windows/s against 105 to 119 at 8 and 16 and 87 to 92 at 64
    (benchmarks/speed.md); 16 elsewhere is unmeasured, kept from before.
    """
    per_device = CPU_BATCH_PER_DEVICE if jax.default_backend() == "cpu" else OTHER_BATCH_PER_DEVICE
    return per_device * (1 if mesh is None else int(mesh.devices.size))


def prior_map_from_checkpoint(
    checkpoint_dir: str | Path,
    occupancy: OccupancyMap,
    grid: Grid,
    input_resolution: float,
    net: NetConfig | None = None,
    which: Which = "best",
    **kwargs,
) -> PriorMap:
    """`prior_map` with the network restored from a run's checkpoints, recorded in `source`.

    The network folder's calibration (`bff_jax.calibration.read_calibration`) applies unless `temper` is
    given: its uniform share, and its companion network's prior map (on the same map and grid, at the
    companion's own resolution, uncalibrated) blended in by its share.
    """
    net, variables, meta = load_variables(checkpoint_dir, net=net, which=which)
    return calibrated_prior_map(checkpoint_dir, net, variables, meta, occupancy, grid, input_resolution, **kwargs)


def calibrated_prior_map(
    checkpoint_dir: str | Path,
    net: NetConfig,
    variables,
    meta: dict,
    occupancy: OccupancyMap,
    grid: Grid,
    input_resolution: float,
    **kwargs,
) -> PriorMap:
    """`prior_map` of a network loaded from `checkpoint_dir` (`load_variables`'s net, variables and meta),
    with the folder's calibration applied as `prior_map_from_checkpoint` says."""
    calibration = {} if "temper" in kwargs else read_calibration(checkpoint_dir)
    kwargs.setdefault("temper", calibration.get("temper", 0.0))
    source = {"checkpoint": meta["checkpoint"], "epoch": meta["epoch"]} | kwargs.pop("source", {})
    if calibration:
        source["calibration"] = calibration
    companion = calibration.get("blend")
    if companion is None:
        return prior_map(variables, net, occupancy, grid, input_resolution, source=source, **kwargs)
    uniform = kwargs.pop("temper")
    pm = prior_map(variables, net, occupancy, grid, input_resolution, source=source, temper=0.0, **kwargs)
    other = prior_map_from_checkpoint(
        companion_folder(checkpoint_dir, companion), occupancy, grid, companion["resolution"], temper=0.0, **kwargs
    )
    mixed = blend(pm.prior, other.prior, companion["share"], uniform)
    used = {"checkpoint": other.source["checkpoint"], "epoch": other.source["epoch"], "share": companion["share"]}
    source = pm.source | {"temper": uniform, "companion": used}
    return dataclasses.replace(pm, prior=np.asarray(mixed, np.float32), source=source)
