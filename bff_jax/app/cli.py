"""The `bff` command line: prior maps, Bayesian updates, evaluation and plots on your own map and tracks."""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
from pathlib import Path
from typing import Literal, get_args

import numpy as np

from bff_jax.alpha import fit_alpha
from bff_jax.app import plots
from bff_jax.app.tables import markdown_table
from bff_jax.floor_field import floor_field, transition_counts
from bff_jax.grid import Grid
from bff_jax.io.maps import read_ros_map
from bff_jax.io.model_file import export_csv, load_model, save_model
from bff_jax.io.tracks import ANGLE_UNITS, LENGTH_UNITS, read_atc_raw_csv, read_curated_csv
from bff_jax.likelihood import MISSING_POLICIES, likelihood_report, percent_of_range
from bff_jax.posterior import posterior, uniform_prior
from bff_jax.prior.prior_maps import CELLS, prior_map_from_checkpoint
from bff_jax.uncertainty import dirichlet_entropy, expected_information_gain, posterior_variance

TrackFormat = Literal["curated", "atc-raw"]
TRACK_FORMATS: tuple[str, ...] = get_args(TrackFormat)


def _pair(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        x = y = float("nan")
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"expected two finite numbers 'x,y' in metres, got {text!r}")
    return x, y


def _unit_interval(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number from 0 to 1, got {text!r}")
    return value


def _box(text: str) -> tuple[float, float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if (
        len(values) != 4
        or not all(math.isfinite(v) for v in values)
        or not (values[0] < values[2] and values[1] < values[3])
    ):
        raise argparse.ArgumentTypeError(
            f"expected four finite numbers 'x_min,y_min,x_max,y_max' in metres, got {text!r}"
        )
    return values


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number of metres, got {text!r}")
    return value


def _read_tracks(args):
    if args.format == "atc-raw":
        return read_atc_raw_csv(args.tracks, args.length_unit or "mm", args.angle_unit)
    return read_curated_csv(args.tracks, args.length_unit or "m", args.angle_unit)


def _add_tracks_args(p):
    p.add_argument(
        "--tracks", required=True, help="CSV with header time,person_id,x,y,velocity,motion_angle (or --format atc-raw)"
    )
    p.add_argument("--format", choices=TRACK_FORMATS, default="curated")
    p.add_argument("--length-unit", choices=sorted(LENGTH_UNITS), help="unit of x, y (default m; mm for atc-raw)")
    p.add_argument("--angle-unit", choices=ANGLE_UNITS, default="rad", help="unit of motion_angle (default rad)")


def cmd_prior(args):
    occupancy = read_ros_map(args.map)
    _, x1, _, y1 = occupancy.grid.extent
    origin = args.origin or occupancy.origin
    grid = Grid.covering(origin[0], origin[1], x1, y1, args.cell)
    pm = prior_map_from_checkpoint(
        args.checkpoint,
        occupancy,
        grid,
        args.resolution,
        cells=args.cells,
        unknown=args.unknown,
        progress=True,
        source={"map": str(args.map)},
    )
    save_model(
        args.out,
        pm.prior,
        grid,
        "prior",
        pm.source | {"input_resolution": args.resolution},
        computed=pm.computed,
        input_resolution=np.array(args.resolution),
        window_scale=np.array(pm.window_scale),
    )
    written = [args.out]
    if args.png:
        written += _model_pngs(pm.prior, grid, occupancy, Path(args.out), f"prior, {args.resolution:g} m/px")
    if args.csv:
        written.append(export_csv(load_model(args.out), args.csv))
    return written


def _model_pngs(probabilities, grid, occupancy, out: Path, title: str) -> list[Path]:
    arrows = plots.save_figure(
        plots.map_of_dynamics_figure({title: probabilities}, grid, occupancy), out.with_suffix(".png")
    )
    dirs = plots.save_figure(
        plots.directions_figure(probabilities, grid, title), out.with_name(out.stem + "_directions.png")
    )
    return [arrows, dirs]


def cmd_update(args):
    prior = load_model(args.prior)
    tracks = _read_tracks(args)
    occupancy = read_ros_map(args.map) if args.png and args.map else None  # read before anything is written
    counts = np.asarray(transition_counts(prior.grid, tracks.x, tracks.y, tracks.motion_angle, prior.k))
    n_inside = int(counts.sum())
    if n_inside == 0:
        raise ValueError(f"{args.tracks}: none of its {len(tracks)} observations lies on the prior's grid {prior.grid}")
    alpha = fit_alpha(prior.probabilities, counts) if args.fit_alpha else args.alpha
    post = np.asarray(posterior(prior.probabilities, counts, alpha))
    variance = np.asarray(posterior_variance(prior.probabilities, counts, alpha)).sum(-1)
    entropy = np.asarray(dirichlet_entropy(prior.probabilities, counts, alpha))
    gain = np.asarray(expected_information_gain(prior.probabilities, counts, alpha))
    provenance = {
        "prior": str(args.prior),
        "prior_provenance": prior.provenance,
        "tracks": str(args.tracks),
        "alpha": float(alpha),
        "alpha_fitted": bool(args.fit_alpha),
        "observations": len(tracks),
        "observations_on_grid": n_inside,
        "dropped_non_finite": tracks.n_dropped,
    }
    save_model(
        args.out,
        post,
        prior.grid,
        "posterior",
        provenance,
        prior=prior.probabilities,
        counts=counts,
        alpha=np.array(alpha),
        variance=variance,
        entropy=entropy,
        information_gain=gain,
    )
    print(
        f"alpha {alpha:.4g} ({'fitted by empirical Bayes' if args.fit_alpha else 'given'}); "
        f"{n_inside} of {len(tracks)} observations on the grid"
    )
    written = [args.out]
    if args.png:
        out = Path(args.out)
        fig = plots.map_of_dynamics_figure({f"posterior, alpha {alpha:.3g}": post}, prior.grid, occupancy)
        written.append(plots.save_figure(fig, out.with_suffix(".png")))
        fig = plots.uncertainty_figure(variance, entropy, gain, prior.grid, occupancy)
        written.append(plots.save_figure(fig, out.with_name(out.stem + "_uncertainty.png")))
    if args.csv:
        written.append(export_csv(load_model(args.out), args.csv))
    return written


def cmd_evaluate(args):
    model = load_model(args.model)
    tracks = _read_tracks(args)
    xy = (tracks.x, tracks.y, tracks.motion_angle)
    report = likelihood_report(model.probabilities, model.grid, *xy, missing=args.missing)
    if report.n_outside == report.n_observations:
        raise ValueError(f"{args.tracks}: none of its {len(tracks)} observations lies on the model's grid {model.grid}")
    upper = likelihood_report(
        np.asarray(floor_field(transition_counts(model.grid, *xy, model.k))), model.grid, *xy, missing=args.missing
    ).value
    uniform = likelihood_report(
        np.asarray(uniform_prior(model.k, model.grid.shape)), model.grid, *xy, missing=args.missing
    ).value
    pct = percent_of_range(report.value, uniform, upper)
    print(
        f"average likelihood L = {report.value:.4f} over {report.n_observations} observations "
        f"({report.n_outside} outside the grid, {report.n_no_model} in cells without a model; missing={args.missing})"
    )
    print(
        markdown_table(
            ["model", "L", "%", "uniform", "upper bound"],
            [[Path(args.model).name, f"{report.value:.4f}", f"{pct:.1f}", f"{uniform:.4f}", f"{upper:.4f}"]],
        ),
        end="",
    )
    return report


def cmd_plot(args):
    model = load_model(args.model)
    occupancy = read_ros_map(args.map) if args.map else None
    fig = plots.map_of_dynamics_figure(
        {f"{Path(args.model).name} ({model.kind})": model.probabilities}, model.grid, occupancy, box=args.box
    )
    return [plots.save_figure(fig, args.out)]


def cmd_export(args):
    return [export_csv(load_model(args.model), args.out)]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bff", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("prior", help="prior map of dynamics for an occupancy map, from a trained network")
    p.add_argument("--map", required=True, help="ROS map YAML")
    p.add_argument(
        "--checkpoint",
        required=True,
        help="a trained prior: its folder, e.g. bff_jax/pretrained/priors/1 (or its checkpoints/)",
    )
    p.add_argument("--resolution", type=_positive, required=True, help="network input resolution in m/px (as trained)")
    p.add_argument("--out", required=True, help="model file to write (.npz)")
    p.add_argument("--cell", type=_positive, default=1.0, help="grid cell size in metres (1.0)")
    p.add_argument("--origin", type=_pair, help="grid origin 'x,y' in metres (default: the map's origin)")
    p.add_argument("--cells", choices=CELLS, default="all")
    p.add_argument(
        "--unknown",
        type=_unit_interval,
        default=1.0,
        help="value of unknown map pixels in the windows, 0..1 (1 = occupied)",
    )
    p.add_argument("--png", action="store_true", help="also write OUT.png (arrows) and OUT_directions.png")
    p.add_argument("--csv", help="also export x, y, p0..p7 to this CSV")
    p.set_defaults(run=cmd_prior)

    p = sub.add_parser("update", help="Bayesian update of a prior with observed tracks")
    p.add_argument("--prior", required=True, help="prior model file (.npz)")
    _add_tracks_args(p)
    group = p.add_mutually_exclusive_group()
    group.add_argument("--alpha", type=float, default=5.0, help="concentration (5, the paper's)")
    group.add_argument("--fit-alpha", action="store_true", help="fit alpha by empirical Bayes on the tracks")
    p.add_argument("--out", required=True, help="posterior model file to write (.npz)")
    p.add_argument("--png", action="store_true", help="also write OUT.png and OUT_uncertainty.png")
    p.add_argument("--map", help="ROS map YAML drawn under the PNGs")
    p.add_argument("--csv", help="also export x, y, p0..p7 to this CSV")
    p.set_defaults(run=cmd_update)

    p = sub.add_parser("evaluate", help="average likelihood of tracks under a model, and its Table I row")
    p.add_argument("--model", required=True)
    _add_tracks_args(p)
    p.add_argument("--missing", choices=MISSING_POLICIES, default="uniform")
    p.set_defaults(run=cmd_evaluate)

    p = sub.add_parser("plot", help="arrows of a model over its map")
    p.add_argument("model")
    p.add_argument("--map", help="ROS map YAML")
    p.add_argument("--out", required=True, help="PNG to write")
    p.add_argument("--box", type=_box, help="x_min,y_min,x_max,y_max in metres")
    p.set_defaults(run=cmd_plot)

    p = sub.add_parser("export", help="a model as CSV: x, y, p0..p7 per cell")
    p.add_argument("model")
    p.add_argument("--out", required=True)
    p.set_defaults(run=cmd_export)
    return parser


def _terminate(signum, frame):
    """SIGTERM as an exception, so that every open atomic write removes its temporary on the way out."""
    raise SystemExit(128 + signum)


def check_outputs(args) -> None:
    """ValueError naming the option unless every output path (--out, --csv) can be written as a file."""
    for option in ("out", "csv"):
        value = getattr(args, option, None)
        if value is None:
            continue
        path = Path(value)
        if path.is_dir():
            raise ValueError(f"--{option} {value}: is a folder; name a file")
        folder = next((p for p in path.absolute().parents if p.exists()), Path("/"))
        if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
            raise ValueError(f"--{option} {value}: cannot write into {folder}")


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "alpha", None) is not None and args.alpha < 0:
        parser.error("--alpha must be >= 0")
    previous = signal.signal(signal.SIGTERM, _terminate)  # so that half-written temporaries are removed
    try:
        check_outputs(args)
        result = args.run(args)
    except ValueError as err:
        print(f"bff {args.command}: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a file system error the checks could not foresee (disk full, permissions changed)
        print(f"bff {args.command}: {err.filename or ''}: {err.strerror or err}", file=sys.stderr)
        return 2
    finally:
        signal.signal(signal.SIGTERM, previous)
    if isinstance(result, list):
        print("wrote " + ", ".join(str(p) for p in result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
