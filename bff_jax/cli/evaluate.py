"""`bff evaluate`: the average likelihood, log score and Brier loss of tracks under a model or a CLiFF-map."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from bff_jax._system import check_memory
from bff_jax.cli import options
from bff_jax.defaults import MISSING_POLICIES, RADIUS_OF_SPACING
from bff_jax.errors import ConfigError, InputError
from bff_jax.tables import markdown_table


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "evaluate", help="L, log score and Brier loss of tracks under a model (or CLiFF-map), and its Table I row"
    )
    p.add_argument(
        "--model",
        required=True,
        help="a model file (.npz), or a CLiFF-map (.xml for mod_ros, .csv for CLiFF-LHMP) on the grid of --map",
    )
    options.add_tracks(p)
    p.add_argument(
        "--missing",
        choices=MISSING_POLICIES,
        default="uniform",
        help="what an observation off the grid or in a cell without a model scores: uniform (default) 1/k, "
        "skip: left out, zero: 0",
    )
    cliff = p.add_argument_group("a CLiFF-map --model")
    cliff.add_argument(
        "--map", help="ROS map YAML whose grid the CLiFF-map is put on, as bff prior makes it (needed for one)"
    )
    cliff.add_argument("--cell", type=options.positive, help="grid cell size in metres (default 1.0)")
    cliff.add_argument("--origin", type=options.pair, help="grid origin 'x,y' in metres (default: the map's origin)")
    cliff.add_argument(
        "--radius",
        type=options.positive,
        help="a cell takes the CLiFF location nearest its centre within this many metres, else it has no model "
        f"(default {RADIUS_OF_SPACING:g} x the spacing of the locations, at least half a cell's diagonal)",
    )
    return p


def run(args):
    import numpy as np

    from bff_jax.floor_field import floor_field, transition_counts
    from bff_jax.likelihood import percent_of_range
    from bff_jax.posterior import uniform_prior
    from bff_jax.scores import scores_from_counts

    name, probabilities, grid, cliff = _evaluated_model(args)
    tracks = options.read_tracks(args)
    k = probabilities.shape[-1]
    xy = (tracks.x, tracks.y, tracks.motion_angle)
    n = len(tracks)
    if n == 0:
        raise InputError(f"--tracks {args.tracks}: no observations to score")
    e = np.asarray(transition_counts(grid, *xy, k))
    report = scores_from_counts(probabilities, e, n, args.missing)
    if report.n_outside == n:
        raise options.off_grid(args, tracks, grid)
    if args.missing == "skip" and report.n_outside + report.n_no_model == n:
        raise InputError(
            f"--missing skip: each of the {n:,} observations is off the grid ({report.n_outside:,}) or in a cell "
            f"without a model ({report.n_no_model:,}): nothing is scored (--missing uniform scores them as uniform)"
        )
    # With skip the references score the observations the model scores: those of the cells it has a model in.
    e_ref, n_ref = e, n
    if args.missing == "skip":
        e_ref = np.where((np.asarray(probabilities).sum(-1) > 0)[..., None], e, 0)
        n_ref = n - int(e.sum()) + int(e_ref.sum())
    upper = scores_from_counts(np.asarray(floor_field(e_ref)), e_ref, n_ref, args.missing)
    uniform = scores_from_counts(np.asarray(uniform_prior(k, grid.shape)), e_ref, n_ref, args.missing)
    print(
        f"average likelihood L = {report.likelihood:.4f}, log score = {report.log_score:.4f} nats/obs, "
        f"Brier loss = {report.brier:.4f} (lower is better) over {n} observations ({report.n_outside} outside "
        f"the grid, {report.n_no_model} in cells without a model; missing={args.missing}; "
        f"{report.n_zero} given probability 0)"
    )
    if report.n_zero:
        print(f"log score: minus infinity: the model gives {report.n_zero} of the observations probability 0")
    pct = percent_of_range(report.likelihood, uniform.likelihood, upper.likelihood)
    log_pct = percent_of_range(report.log_score, uniform.log_score, upper.log_score)
    anchored = math.isfinite(uniform.log_score) and math.isfinite(upper.log_score)  # --missing zero: -inf, no range
    rows = [
        [
            name,
            f"{report.likelihood:.4f}",
            _percent(pct),
            f"{report.log_score:.4f}",
            _percent(log_pct),
            f"{report.brier:.4f}",
            str(report.n_zero),
        ],
        [
            "uniform",
            f"{uniform.likelihood:.4f}",
            "0.0",
            f"{uniform.log_score:.4f}",
            "0.0" if anchored else "n/a",
            f"{uniform.brier:.4f}",
            str(uniform.n_zero),
        ],
        [
            "upper bound (FF of these tracks, in-sample)",
            f"{upper.likelihood:.4f}",
            "100.0",
            f"{upper.log_score:.4f}",
            "100.0" if anchored else "n/a",
            f"{upper.brier:.4f}",
            str(upper.n_zero),
        ],
    ]
    if cliff is not None:
        rows.insert(1, _nearest_row(args, name, cliff, xy, k, uniform.likelihood, upper.likelihood))
    header = ["model", "L", "L %", "log score, nats/obs", "log %", "Brier loss (lower is better)", "p = 0"]
    print(markdown_table(header, rows), end="")
    return report


def _nearest_row(args, name: str, cliff, xy, k: int, uniform: float, upper: float) -> list[str]:
    """The CLiFF-map scored with each observation at its own nearest location, as a table row."""
    from bff_jax.cliff_maps import observation_likelihood
    from bff_jax.likelihood import percent_of_range

    cliff_map, radius = cliff
    x, y, angles = xy
    nearest = observation_likelihood(cliff_map, x, y, angles, k, radius, args.missing)
    print(
        f"each observation at its nearest location instead (within {radius:g} m): L = {nearest.value:.4f} "
        f"({nearest.n_no_model} without one)"
    )
    share = percent_of_range(nearest.value, uniform, upper)
    return [f"{name} (nearest location per observation)", f"{nearest.value:.4f}", f"{share:.1f}", "", "", "", ""]


def is_cliff(path: str) -> bool:
    return Path(path).suffix.lower() in (".xml", ".csv")


def _evaluated_model(args):
    """(name, probabilities, grid, (CLiFF-map, radius) or None) of --model: a model file, or a CLiFF-map on
    the grid of --map."""
    from bff_jax.io.model_file import load_model

    grid_options = [f"--{o}" for o in ("map", "origin", "cell", "radius") if getattr(args, o) is not None]
    if not is_cliff(args.model):
        if grid_options:
            raise ConfigError(
                f"{', '.join(grid_options)}: only for a CLiFF-map --model (.xml or .csv); "
                f"{args.model} is a model file with its own grid"
            )
        model = load_model(args.model)
        return Path(args.model).name, model.modelled_probabilities(), model.grid, None
    if args.map is None:
        raise ConfigError(
            f"--model {args.model}: a CLiFF-map needs --map (the ROS map YAML whose grid it is put on, "
            "with --origin and --cell as in bff prior)"
        )
    return _cliff_model(args)


def _percent(value: float) -> str:
    """A percent of the range, or n/a where the range has no finite ends (a log score of -inf)."""
    return f"{value:.1f}" if math.isfinite(value) else "n/a"


BYTES_PER_CLIFF_CELL = 450  # peak memory per cell of a CLiFF-map put on a grid: 1.09 GB for 2.4 million cells


def _cliff_model(args):
    from bff_jax.cliff_maps import cliff_to_grid, default_radius, no_cell_modelled
    from bff_jax.io.cliff import read_cliff
    from bff_jax.io.maps import read_ros_map

    cliff = read_cliff(args.model)
    grid = options.map_grid(read_ros_map(args.map), args, 1.0 if args.cell is None else args.cell)
    check_memory(
        BYTES_PER_CLIFF_CELL * grid.n_cells,
        f"--model {args.model} on the {grid.n_cells:,} cells of {grid.resolution:g} m over --map {args.map}",
        "a larger --cell",
    )
    radius = args.radius if args.radius is not None else default_radius(cliff, grid.resolution)
    probabilities = cliff_to_grid(cliff, grid, 8, radius)
    modelled = int((probabilities.sum(-1) > 0).sum())
    if not modelled:
        raise InputError(f"--model {args.model}: {no_cell_modelled(cliff, grid, radius)}")
    print(
        f"{args.model}: CLiFF-map of {cliff.n_locations:,} locations ({cliff.n_components:,} components) on "
        f"{grid.shape[0]} x {grid.shape[1]} cells of {grid.resolution:g} m; {modelled:,} cells have a location "
        f"within {radius:g} m of their centre"
    )
    return Path(args.model).name, probabilities, grid, (cliff, radius)
