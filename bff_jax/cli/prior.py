"""`bff prior`: the prior map of dynamics of an occupancy map, from a trained network."""

from __future__ import annotations

import argparse
import math
import warnings
from pathlib import Path

from bff_jax import pretrained
from bff_jax.cli import console, options
from bff_jax.defaults import CELLS, DEFAULT_ALPHA
from bff_jax.errors import ConfigError, InputError

OUTPUT_SUFFIXES = ("_directions.png",)  # beside OUT.png, with --png


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("prior", help="prior map of dynamics for an occupancy map, from a trained network")
    p.add_argument("--map", required=True, help="ROS map YAML")
    p.add_argument(
        "--checkpoint",
        help="a trained network: its checkpoint folder (with checkpoints/ inside), or a shipped set "
        "pretrained:NAME (default: the manifest's default set; bff pretrained lists them)",
    )
    p.add_argument(
        "--resolution",
        type=options.positive,
        help="metres per pixel of the network's input windows, as it was trained (not the grid cell: --cell); "
        "required with a folder (default for a shipped set: its best-scoring one)",
    )
    p.add_argument("--out", required=True, help="model file to write (.npz)")
    p.add_argument("--cell", type=options.positive, default=1.0, help="grid cell size in metres (default 1.0)")
    p.add_argument(
        "--origin",
        type=options.pair,
        help="grid origin 'x,y' in metres (default: the map's origin); write --origin=-12.5,-3 when x is negative",
    )
    p.add_argument(
        "--cells",
        choices=CELLS,
        default="all",
        help="all (default): run the network on every cell; free: only on cells with free space, the rest uniform",
    )
    p.add_argument(
        "--unknown",
        type=options.unit_interval,
        default=1.0,
        help="value of unknown map pixels in the windows, 0..1 (default 1 = occupied)",
    )
    p.add_argument(
        "--alpha",
        type=options.non_negative,
        default=None,
        help=f"concentration stored with the prior (default: the network's alpha map where it has a concentration "
        f"head, else {DEFAULT_ALPHA:g}, the paper's)",
    )
    p.add_argument("--png", action="store_true", help="also write OUT.png (arrows) and OUT_directions.png")
    p.add_argument(
        "--csv",
        type=options.suffixed(".csv", "table"),
        help="also export x, y (metres), p0..p7 to this CSV (default: none)",
    )
    return p


def run(args) -> list[Path]:
    from bff_jax.io.maps import read_ros_map
    from bff_jax.io.model_file import export_csv, load_model
    from bff_jax.prior.inference import load_variables
    from bff_jax.prior.prior_maps import calibrated_prior_map

    occupancy = read_ros_map(args.map)
    grid = options.map_grid(occupancy, args, args.cell)
    _check_cells_on_map(args, occupancy, grid)
    folder, resolution = network(args.checkpoint, args.resolution)
    with console.stderr_kept_on_failure():
        net, variables, meta = load_variables(folder)
    # The network's calibration (its uniform share, a companion network blended in) applies.
    pm = calibrated_prior_map(
        folder,
        net,
        variables,
        meta,
        occupancy,
        grid,
        resolution,
        cells=args.cells,
        unknown=args.unknown,
        progress=True,
        source={"map": str(args.map)},
    )
    written = [pm.save(args.out, alpha=args.alpha)]
    if args.png:
        written += options.model_pngs(pm.prior, grid, occupancy, Path(args.out), f"prior, {resolution:g} m/px")
    if args.csv:
        written.append(export_csv(load_model(args.out), args.csv))
    return written


ALL_BUT_OFF_MAP = 0.99  # the share of the grid's cells off the map that is refused (prior_map warns from half)


def _check_cells_on_map(args, occupancy, grid) -> None:
    """Refuse, before any network runs, a grid nearly all off the map or --cells free with no free cell."""
    from bff_jax.prior.prior_maps import free_cells, off_map_share

    x0, x1, y0, y1 = occupancy.grid.extent
    cx, cy = grid.cell_centres()
    off = off_map_share(occupancy, cx, cy)
    where = f"--origin {grid.origin[0]:g},{grid.origin[1]:g} and --cell {args.cell:g} over --map {args.map}"
    if off >= ALL_BUT_OFF_MAP and (args.cell > x1 - x0 or args.cell > y1 - y0):
        raise InputError(
            f"--cell {args.cell:g} m over --map {args.map} ({x1 - x0:g} x {y1 - y0:g} m): the cells are larger "
            "than the map, so no cell centre lies on it; smaller cells?"
        )
    if off >= ALL_BUT_OFF_MAP:
        raise InputError(
            f"{where}: {100 * off:.1f} % of the grid's {grid.n_cells:,} cells lie off the map "
            f"(x {x0:g} to {x1:g}, y {y0:g} to {y1:g} m); an --origin on or near the map?"
        )
    if args.cells == "free" and not free_cells(occupancy, grid).any():
        raise InputError(f"--cells free: no cell of the grid holds a free pixel of --map {args.map}; --cells all?")


def network(checkpoint: str | None, resolution: float | None) -> tuple[Path, float]:
    """(checkpoint folder, m/px) of --checkpoint and --resolution, the defaults filled in and said."""
    if checkpoint is None:
        prior_set, best, why = pretrained.default()
        print(f"--checkpoint: {pretrained.PREFIX}{prior_set.name} ({why}; bff pretrained lists the sets)")
        if resolution is None:
            print(f"--resolution: {best:g} m/px (the default's)")
            resolution = best
        return _set_folder(prior_set, resolution), resolution
    if checkpoint.startswith(pretrained.PREFIX):
        prior_set = pretrained.load(checkpoint)
        if resolution is None:
            resolution, _ = prior_set.best_resolution()
            print(f"--resolution: {resolution:g} m/px ({checkpoint}'s best; bff pretrained lists them)")
        return _set_folder(prior_set, resolution), resolution
    if resolution is None:
        raise ConfigError(
            f"--resolution is required with a checkpoint folder ({checkpoint}): the m/px it was trained at"
        )
    _warn_if_named_otherwise(Path(checkpoint), resolution)
    return Path(checkpoint), resolution


def _set_folder(prior_set: pretrained.PriorSet, resolution: float) -> Path:
    try:
        return prior_set.checkpoint(resolution)
    except ConfigError as err:
        raise ConfigError(f"--checkpoint: {err} (bff pretrained lists them)") from None


def _warn_if_named_otherwise(folder: Path, resolution: float) -> None:
    """A run's priors/<resolution>/ folder used at another --resolution is most likely a mistake."""
    folder = folder.parent if folder.name == "checkpoints" else folder
    try:
        named = float(folder.name)
    except ValueError:
        return
    if folder.parent.name == "priors" and not math.isclose(named, resolution):
        warnings.warn(
            f"--resolution {resolution:g} m/px, but {folder} is a run's network for {named:g} m/px", stacklevel=2
        )
