"""`bff export`: a model as CSV, or as a CLiFF-map (mod_ros XML, CLiFF-LHMP CSV) for the planners that read those."""

from __future__ import annotations

import argparse
from pathlib import Path

from bff_jax._system import check_memory
from bff_jax.cli import options
from bff_jax.defaults import DEFAULT_ANGLE_SIGMA, DEFAULT_SPEED, DEFAULT_SPEED_SIGMA
from bff_jax.errors import ConfigError, InputError

FORMATS = ("csv", "cliff-xml", "cliff-csv")


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "export", help="a model as CSV (x, y, n, p0..p7 per cell) or as a CLiFF-map (mod_ros XML, CLiFF-LHMP CSV)"
    )
    p.add_argument("model", help="model file (.npz)")
    p.add_argument("--out", required=True, help="file to write")
    p.add_argument(
        "--to",
        choices=FORMATS,
        default="csv",
        help="csv (default): x, y, n, p0..p7 per cell; cliff-xml: the mod_ros XML; cliff-csv: the CLiFF-LHMP CSV "
        "(a location per cell, a component per direction bin weighted by its probability)",
    )
    p.add_argument(
        "--speed",
        type=options.positive_speed,
        help=f"mean speed of every CLiFF component, m/s (default {DEFAULT_SPEED:g})",
    )
    p.add_argument(
        "--angle-sigma",
        type=options.positive_angle,
        help=f"angular standard deviation of the CLiFF components, rad (default pi/16 = {DEFAULT_ANGLE_SIGMA:.4f}: "
        "95 %% of a bin's mass stays in it)",
    )
    p.add_argument(
        "--speed-sigma",
        type=options.positive_speed,
        help=f"speed standard deviation of the components, m/s (default {DEFAULT_SPEED_SIGMA:g})",
    )
    p.add_argument(
        "--cells",
        choices=("computed", "observed", "all"),
        help="which cells a CLiFF-map gets: computed (default) those the prior network was applied to (a model "
        "file's cell_computed; every cell of one without it) or where people were observed, observed: only "
        "where people were observed (a posterior's evidence; fewer locations for a client that scans them all), "
        "all: every cell, uncomputed ones as uniform",
    )
    p.add_argument(
        "--map",
        help="occupancy map (ROS .yaml): a CLiFF-map leaves out the cells whose centre is on an occupied pixel "
        "(for a model file that does not know its walls; default: none)",
    )
    options.add_tracks(
        p,
        required=False,
        purpose="tracks whose mean speed per cell and direction the components take (default: none, --speed)",
    )
    return p


# Peak memory per grid cell, measured on 360,000 cells (the CLiFF-map's arrays and their checks, or the table).
BYTES_PER_CELL = {"csv": 400, "cliff-xml": 1500, "cliff-csv": 1500}


def run(args) -> list[Path]:
    import numpy as np

    from bff_jax.cliff_maps import bin_leak, cliff_from_probabilities
    from bff_jax.io.cliff import write_cliff_csv, write_cliff_xml
    from bff_jax.io.model_file import export_csv, load_model

    unread = options.track_options_without_tracks(args)
    if unread is not None:
        raise unread
    wanted = {"csv": ".csv", "cliff-xml": ".xml", "cliff-csv": ".csv"}[args.to]
    if Path(args.out).suffix.lower() != wanted:
        raise ConfigError(f"--out {args.out}: --to {args.to} writes a {wanted} file (readers tell the formats by it)")
    model = load_model(args.model)
    check_memory(
        BYTES_PER_CELL[args.to] * model.grid.n_cells,
        f"--to {args.to} of the {model.grid.n_cells:,} cells of {args.model}",
        "export a coarser model (bff prior --cell)",
    )
    cliff_only = [
        f"--{o.replace('_', '-')}"
        for o in ("speed", "tracks", "angle_sigma", "speed_sigma", "cells", "map")
        if getattr(args, o) is not None
    ]
    if args.to == "csv":
        if cliff_only:
            raise ConfigError(f"{', '.join(cliff_only)}: only with --to cliff-xml or --to cliff-csv")
        return [export_csv(model, args.out)]
    speed, how = _speeds(args, model)
    angle_sigma = DEFAULT_ANGLE_SIGMA if args.angle_sigma is None else args.angle_sigma
    speed_sigma = DEFAULT_SPEED_SIGMA if args.speed_sigma is None else args.speed_sigma
    cells, why = _cells(args, model)
    evidence = np.asarray(model.dirichlet.n_observations() + model.dirichlet.alpha, np.float64)
    cliff = cliff_from_probabilities(
        model.probabilities, model.grid, speed, angle_sigma, speed_sigma, evidence=evidence, cells=cells
    )
    if args.to == "cliff-xml":
        written = write_cliff_xml(cliff, args.out, model.grid.resolution)
    else:
        written = write_cliff_csv(cliff, args.out)
    print(
        f"{args.model}: one component per direction bin in each of {int((cliff.weight.sum(-1) > 0).sum()):,} "
        f"cells ({why}); observation_ratio: each cell's share of the written cells' N + alpha; "
        f"angle sigma {angle_sigma:.4g} rad (variance {angle_sigma**2:.4g} rad^2: read back, a bin keeps "
        f"{100 * (1 - bin_leak(angle_sigma, model.k)):.1f} % of its mass), speed {how}, speed sigma {speed_sigma:g} m/s"
    )
    return [written]


def _cells(args, model):
    """((rows, cols) bool cells to write, how they were chosen) for a CLiFF-map."""
    import numpy as np

    from bff_jax.io.maps import read_ros_map

    computed = model.cells.get("computed")
    observed = np.asarray(model.dirichlet.n_observations()) > 0
    if args.cells == "observed":
        if not observed.any():
            raise InputError(f"--cells observed: {args.model} holds no observations (a prior); use computed or all")
        cells = observed
        why = f"the {int(cells.sum()):,} of {cells.size:,} observed"
    elif args.cells == "all" or computed is None:
        cells = np.ones(model.grid.shape, bool)
        why = "every cell" if args.cells == "all" else "every cell: the model file has no cell_computed"
    else:
        cells = np.asarray(computed, bool) | observed
        why = f"the {int(cells.sum()):,} of {cells.size:,} computed or observed"
    if args.map is not None:
        occupancy = read_ros_map(args.map)
        options.warn_if_apart(args.map, occupancy, model.grid)
        cx, cy = model.grid.cell_centres()
        row, col, inside = occupancy.grid.cell_index(cx, cy)
        walls = np.asarray(inside) & occupancy.occupied[np.asarray(row), np.asarray(col)]
        why += f", less the {int((cells & walls).sum()):,} of them on occupied pixels of --map {args.map}"
        cells = cells & ~walls
    if not (cells & (np.asarray(model.probabilities).sum(-1) > 0)).any():
        raise InputError(f"--to {args.to}: no cell with a model is left to write ({why}); nothing written")
    return cells, why


def _speeds(args, model):
    """(speed of the components: one number or per cell and direction, how it was chosen)."""
    from bff_jax.cliff_maps import mean_speeds

    if args.speed is not None and args.tracks is not None:
        raise ConfigError("--speed and --tracks: give one (a speed for every component, or the tracks' mean speeds)")
    if args.tracks is not None:
        tracks = options.read_tracks(args)
        try:
            speed = mean_speeds(model.grid, tracks.x, tracks.y, tracks.motion_angle, tracks.velocity, model.k)
        except InputError as err:
            raise InputError(f"--tracks {args.tracks}: {err}") from None
        return speed, f"mean speeds per cell and direction of {args.tracks}"
    if args.speed is not None:
        return args.speed, f"{args.speed:g} m/s"
    return DEFAULT_SPEED, f"{DEFAULT_SPEED:g} m/s (model files hold no speeds; --speed or --tracks)"
