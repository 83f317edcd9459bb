"""Prior maps of dynamics: the network applied at every cell centre of a grid."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Literal, get_args

import numpy as np

from bff_jax._files import atomic_path
from bff_jax.grid import Grid
from bff_jax.io.maps import OccupancyMap
from bff_jax.parallel import Mesh, batch_placer
from bff_jax.prior.checkpoints import Which
from bff_jax.prior.inference import batched, jitted_predict, load_variables
from bff_jax.prior.nets import NetConfig
from bff_jax.prior.windows import window_scale, windows_at

FORMAT_VERSION = 1
Cells = Literal["all", "free"]
CELLS: tuple[str, ...] = get_args(Cells)


@dataclasses.dataclass(frozen=True)
class PriorMap:
    """A prior map of dynamics with what made it.

    Attributes:
      prior: (rows, cols, k) float32, rows summing to 1.
      grid: its cells.
      input_resolution: metres per network input pixel.
      window_scale: map pixels per input pixel.
      computed: (rows, cols) bool, cells the network was applied to (the rest
        are uniform).
      source: provenance, e.g. {"checkpoint": ..., "map": ..., "net": {...}}.
    """

    prior: np.ndarray
    grid: Grid
    input_resolution: float
    window_scale: int
    computed: np.ndarray
    source: dict

    def save(self, path: str | Path) -> Path:
        """Write a .npz: prior, computed, origin, resolution, shape, input_resolution,
        window_scale, format_version, and source as a JSON string. Atomic."""
        path = Path(path)
        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            np.savez_compressed(
                f,
                prior=self.prior.astype(np.float32),
                computed=self.computed,
                origin=np.array(self.grid.origin),
                resolution=np.array(self.grid.resolution),
                shape=np.array(self.grid.shape),
                input_resolution=np.array(self.input_resolution),
                window_scale=np.array(self.window_scale),
                format_version=np.array(FORMAT_VERSION),
                source=np.array(json.dumps(self.source)),
            )
        return path

    @classmethod
    def load(cls, path: str | Path) -> PriorMap:
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                fields = {name: z[name] for name in z.files}
        except (OSError, ValueError) as err:
            raise ValueError(f"{path}: not a prior map file: {err}") from None
        missing = {
            "prior",
            "computed",
            "origin",
            "resolution",
            "shape",
            "input_resolution",
            "window_scale",
            "source",
        } - set(fields)
        if missing:
            raise ValueError(f"{path}: prior map file lacks {', '.join(sorted(missing))}")
        grid = Grid(tuple(fields["origin"]), float(fields["resolution"]), tuple(fields["shape"]))
        prior = fields["prior"]
        if prior.shape[:2] != grid.shape:
            raise ValueError(f"{path}: prior shape {prior.shape} does not match grid {grid.shape}")
        return cls(
            prior,
            grid,
            float(fields["input_resolution"]),
            int(fields["window_scale"]),
            fields["computed"],
            json.loads(str(fields["source"])),
        )


def free_cells(occupancy: OccupancyMap, grid: Grid) -> np.ndarray:
    """(rows, cols) bool: cells with at least one free map pixel."""
    rows, cols = np.nonzero(occupancy.values == 0)
    x, y = occupancy.grid.cell_centres()
    row, col, inside = grid.cell_index(x[rows, cols], y[rows, cols])
    out = np.zeros(grid.shape, bool)
    inside = np.asarray(inside)
    out[np.asarray(row)[inside], np.asarray(col)[inside]] = True
    return out


def prior_map(
    variables,
    net: NetConfig,
    occupancy: OccupancyMap,
    grid: Grid,
    input_resolution: float,
    cells: Cells = "all",
    batch: int = 256,
    unknown: float = 1.0,
    progress: bool = False,
    source: dict | None = None,
    mesh: Mesh | None = None,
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
      batch: windows per inference call.
      mesh: a `bff_jax.parallel.data_mesh()` to split each batch over its
        devices (batch must divide over them).
    """
    if cells not in CELLS:
        raise ValueError(f"cells: must be one of {', '.join(CELLS)}, got {cells!r}")
    scale = window_scale(input_resolution, occupancy.resolution)
    mask = np.ones(grid.shape, bool) if cells == "all" else free_cells(occupancy, grid)
    cx, cy = grid.cell_centres()
    rows, cols = np.nonzero(mask)
    predict = jitted_predict(net, mesh)
    put = batch_placer(mesh, batch=batch)
    windows = windows_at(occupancy, cx[rows, cols], cy[rows, cols], scale, net.window, unknown)
    probs = batched(lambda w: predict(variables, put(w)), windows, batch, progress="prior map" if progress else None)
    prior = np.full((*grid.shape, net.k), 1.0 / net.k, np.float32)
    if rows.size:
        # Renormalise in float64: softmax outputs sum to 1 only to float32 rounding.
        p = probs.astype(np.float64)
        prior[rows, cols] = p / p.sum(axis=-1, keepdims=True)
    src = {"net": net.to_dict(), "cells": cells, "unknown": unknown} | (source or {})
    return PriorMap(prior, grid, float(input_resolution), scale, mask, src)


def prior_map_from_checkpoint(
    checkpoint_dir: str | Path,
    occupancy: OccupancyMap,
    grid: Grid,
    input_resolution: float,
    net: NetConfig | None = None,
    which: Which = "best",
    **kwargs,
) -> PriorMap:
    """`prior_map` with the network restored from a run's checkpoints, recorded in `source`."""
    net, variables, meta = load_variables(checkpoint_dir, net=net, which=which)
    source = {"checkpoint": meta["checkpoint"], "epoch": meta["epoch"]} | kwargs.pop("source", {})
    return prior_map(variables, net, occupancy, grid, input_resolution, source=source, **kwargs)
