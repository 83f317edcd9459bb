"""The `bff` command line: prior maps, Bayesian updates, evaluation and plots on your own map and tracks."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import signal
import sys
from pathlib import Path
from typing import Literal, get_args

import numpy as np

from bff_jax._checks import MAX_ALPHA
from bff_jax.alpha import fit_alpha
from bff_jax.app import plots
from bff_jax.app.tables import markdown_table
from bff_jax.dirichlet import DEFAULT_ALPHA
from bff_jax.floor_field import floor_field, transition_counts
from bff_jax.grid import Grid
from bff_jax.io.maps import read_ros_map
from bff_jax.io.model_file import export_csv, load_model, save_model
from bff_jax.io.tracks import ANGLE_UNITS, LENGTH_UNITS, read_atc_raw_csv, read_curated_csv
from bff_jax.likelihood import MISSING_POLICIES, likelihood_report, percent_of_range
from bff_jax.posterior import uniform_prior
from bff_jax.prior.prior_maps import CELLS, prior_map_from_checkpoint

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


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (math.isfinite(value) and 0 <= value <= MAX_ALPHA):
        raise argparse.ArgumentTypeError(f"must be a number from 0 to {MAX_ALPHA:g}, got {text!r}")
    return value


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
    written = [pm.save(args.out, alpha=args.alpha)]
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


def _alpha_text(alpha) -> str:
    a = np.asarray(alpha)
    return f"{float(a):.4g}" if a.ndim == 0 else f"per cell {float(a.min()):.4g} to {float(a.max()):.4g}"


def cmd_update(args):
    model = load_model(args.prior)
    tracks = _read_tracks(args)
    occupancy = read_ros_map(args.map) if args.png and args.map else None  # read before anything is written
    before = model.n_observations
    origin = "a prior" if before == 0 else f"a posterior with {before:,} observations already in"
    print(f"{args.prior}: {origin}, alpha {_alpha_text(model.dirichlet.alpha)}")
    counts = np.asarray(transition_counts(model.grid, tracks.x, tracks.y, tracks.motion_angle, model.k))
    n_inside = int(counts.sum())
    if n_inside == 0:
        raise ValueError(f"{args.tracks}: none of its {len(tracks)} observations lies on the model's grid {model.grid}")
    updated = model.dirichlet.update(counts)
    total = before + n_inside
    if args.fit_alpha:
        updated = updated.with_alpha(fit_alpha(updated.prior, updated.counts))
        how = f"refitted by empirical Bayes on all {total:,} observations"
    elif args.alpha is not None:
        updated = updated.with_alpha(args.alpha)
        how = "given by --alpha"
    else:
        how = f"kept from {args.prior}"
    step = {
        "tracks": str(args.tracks),
        "observations": len(tracks),
        "observations_on_grid": n_inside,
        "dropped_non_finite": tracks.n_dropped,
        "alpha": np.asarray(updated.alpha).tolist(),
        "alpha_fitted": bool(args.fit_alpha),
    }
    earlier = model.provenance.get("updates", [])
    provenance = model.provenance | {"updates": [*(earlier if isinstance(earlier, list) else [earlier]), step]}
    save_model(args.out, updated, model.grid, provenance, cells=model.cells)
    print(
        f"alpha {_alpha_text(updated.alpha)} ({how}); {n_inside:,} of {len(tracks):,} observations on the grid; "
        f"{total:,} in the posterior"
    )
    written = [Path(args.out)]
    if args.png:
        out = Path(args.out)
        mean = np.asarray(updated.mean())
        fig = plots.map_of_dynamics_figure(
            {f"posterior, alpha {_alpha_text(updated.alpha)}": mean}, model.grid, occupancy
        )
        written.append(plots.save_figure(fig, out.with_suffix(".png")))
        variance, entropy, gain = (
            np.asarray(v) for v in (updated.variance().sum(-1), updated.entropy(), updated.information_gain())
        )
        fig = plots.uncertainty_figure(variance, entropy, gain, model.grid, occupancy)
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
    p.add_argument(
        "--origin",
        type=_pair,
        help="grid origin 'x,y' in metres (default: the map's origin); write --origin=-12.5,-3 when x is negative",
    )
    p.add_argument("--cells", choices=CELLS, default="all")
    p.add_argument(
        "--unknown",
        type=_unit_interval,
        default=1.0,
        help="value of unknown map pixels in the windows, 0..1 (1 = occupied)",
    )
    p.add_argument(
        "--alpha",
        type=_non_negative,
        default=DEFAULT_ALPHA,
        help="concentration stored with the prior (5, the paper's)",
    )
    p.add_argument("--png", action="store_true", help="also write OUT.png (arrows) and OUT_directions.png")
    p.add_argument("--csv", help="also export x, y, p0..p7 to this CSV")
    p.set_defaults(run=cmd_prior)

    p = sub.add_parser("update", help="Bayesian update of a prior or a posterior with observed tracks (counts add up)")
    p.add_argument("--prior", required=True, help="prior or posterior model file (.npz)")
    _add_tracks_args(p)
    group = p.add_mutually_exclusive_group()
    group.add_argument("--alpha", type=_non_negative, help="concentration (default: the one in the --prior file)")
    group.add_argument(
        "--fit-alpha", action="store_true", help="refit alpha by empirical Bayes on all the counts, old and new"
    )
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
    p.add_argument(
        "--box", type=_box, help="x_min,y_min,x_max,y_max in metres (--box=-5,-5,5,5 when x_min is negative)"
    )
    p.set_defaults(run=cmd_plot)

    p = sub.add_parser("export", help="a model as CSV: x, y, p0..p7 per cell")
    p.add_argument("model")
    p.add_argument("--out", required=True)
    p.set_defaults(run=cmd_export)
    return parser


def _terminate(signum, frame):
    """SIGTERM as an exception, so that every open atomic write removes its temporary on the way out."""
    raise SystemExit(128 + signum)


_PNG_SUFFIXES = {"prior": ("_directions.png",), "update": ("_uncertainty.png",)}
_INPUTS = ("tracks", "map", "model", "checkpoint")


def planned_outputs(args) -> list[tuple[str, Path]]:
    """(option, path) of every file the command will write: --out, --csv and the PNGs --png adds beside --out."""
    outputs = [(f"--{option}", Path(v)) for option in ("out", "csv") if (v := getattr(args, option, None)) is not None]
    if getattr(args, "png", False):
        out = Path(args.out)
        names = [out.with_suffix(".png"), *(out.with_name(out.stem + s) for s in _PNG_SUFFIXES[args.command])]
        outputs += [("--png", p) for p in names]
    return outputs


def check_outputs(args) -> None:
    """ValueError naming the option unless every output can be written as a file, and no two outputs, nor an
    output and an input, are one file (--out may be the --prior of an update: the file is read first)."""
    inputs = {Path(v).absolute(): f"--{name}" for name in _INPUTS if (v := getattr(args, name, None)) is not None}
    seen: dict[Path, str] = {}
    for option, path in planned_outputs(args):
        where = path.absolute()
        if where in seen or where in inputs:
            raise ValueError(f"{option} {path}: is also {seen.get(where) or inputs[where]}; name another file")
        seen[where] = option
        if path.is_dir():
            raise ValueError(f"{option} {path}: is a folder; name a file")
        folder = next((p for p in where.parents if p.exists()), Path("/"))
        if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
            raise ValueError(f"{option} {path}: cannot write into {folder}")


@contextlib.contextmanager
def all_or_nothing(paths: list[Path]):
    """On any failure, remove the outputs this command wrote before it failed, so that it leaves no output."""
    before = {p: p.stat().st_mtime_ns if p.exists() else None for p in paths}
    try:
        yield
    except BaseException:
        for path, mtime in before.items():
            if path.exists() and path.stat().st_mtime_ns != mtime:
                path.unlink()
        raise


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = signal.signal(signal.SIGTERM, _terminate)  # so that half-written temporaries are removed
    try:
        check_outputs(args)
        with all_or_nothing([path for _, path in planned_outputs(args)]):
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
