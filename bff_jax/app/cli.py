"""The `bff` command line: prior maps, Bayesian updates, evaluation and plots on your own map and tracks."""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import os
import re
import shutil
import signal
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

from bff_jax._checks import MAX_ALPHA
from bff_jax._files import temp_prefix
from bff_jax.alpha import fit_alpha
from bff_jax.app import plots, rundir
from bff_jax.app.tables import markdown_table
from bff_jax.cliff_maps import (
    DEFAULT_ANGLE_SIGMA,
    DEFAULT_SPEED,
    DEFAULT_SPEED_SIGMA,
    RADIUS_OF_SPACING,
    bin_leak,
    cliff_from_probabilities,
    cliff_to_grid,
    default_radius,
    mean_speeds,
    no_cell_modelled,
    observation_likelihood,
)
from bff_jax.dirichlet import DEFAULT_ALPHA, DirichletMap
from bff_jax.effective_counts import effective_counts, people_per_cell
from bff_jax.floor_field import floor_field, transition_counts
from bff_jax.grid import Grid
from bff_jax.io.cliff import read_cliff, write_cliff_csv, write_cliff_xml
from bff_jax.io.maps import map_image_path, read_ros_map
from bff_jax.io.model_file import export_csv, load_model, save_model
from bff_jax.io.tracks import (
    ANGLE_UNITS,
    DEFAULT_MIN_SPEED,
    LENGTH_UNITS,
    TRACK_FORMATS,
    LengthUnit,
    detect_format,
    read_atc_raw_csv,
    read_curated_csv,
    read_headerless_csv,
)
from bff_jax.likelihood import MISSING_POLICIES, likelihood_report, percent_of_range
from bff_jax.periods import HOUR_S, all_day_maps, fit_period_alphas, n_periods, period_counts, period_index
from bff_jax.posterior import uniform_prior
from bff_jax.prior.inference import load_variables
from bff_jax.prior.prior_maps import CELLS, prior_map


def _pair(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        x = y = float("nan")
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"expected two finite numbers 'x,y' in metres, got {text!r}")
    return x, y


def _number(ok, requirement: str):
    """An argparse type: a finite float for which `ok` holds, else an error saying `requirement`."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and ok(value)):
            raise argparse.ArgumentTypeError(f"{requirement}, got {text!r}")
        return value

    return parse


_unit_interval = _number(lambda v: 0 <= v <= 1, "expected a number from 0 to 1")
_non_negative = _number(lambda v: 0 <= v <= MAX_ALPHA, f"must be a number from 0 to {MAX_ALPHA:g}")
_speed = _number(lambda v: v >= 0, "must be a number of m/s >= 0")
_positive = _number(lambda v: v > 0, "must be a positive number of metres")
_positive_angle = _number(lambda v: 0 < v <= 2 * math.pi, "must be a positive angle of radians, at most 2 pi")
_positive_speed = _number(lambda v: v > 0, "must be a positive number of m/s")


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


_READERS = {"curated": read_curated_csv, "headerless": read_headerless_csv, "atc-raw": read_atc_raw_csv}
_FOUND = {
    "curated": "a header: curated CSV",
    "headerless": "no header, 6 columns: time,person_id,x,y,velocity,motion_angle",
    "atc-raw": "no header, 8 columns: ATC raw (mm unless --length-unit)",
}


def _read_tracks(args):
    track_format = args.format
    if track_format == "auto":
        track_format = detect_format(args.tracks)
        print(f"{args.tracks}: {_FOUND[track_format]} (--format auto)")
    unit: LengthUnit = args.length_unit or ("mm" if track_format == "atc-raw" else "m")
    tracks = _READERS[track_format](args.tracks, unit, args.angle_unit, args.min_speed)
    if tracks.n_slow:
        print(
            f"{args.tracks}: {tracks.n_slow:,} rows slower than --min-speed {args.min_speed:g} m/s left out (standing)"
        )
    return tracks


def _add_tracks_args(p, required: bool = True, purpose: str = "track CSV"):
    p.add_argument(
        "--tracks",
        required=required,
        help=f"{purpose}: with header time,person_id,x,y,velocity,motion_angle, headerless with those 6 columns, "
        "or ATC raw",
    )
    p.add_argument(
        "--format",
        choices=("auto", *TRACK_FORMATS),
        default="auto",
        help="auto (default): a first line with a non-number is a header; else 6 columns headerless, 8 ATC raw",
    )
    p.add_argument("--length-unit", choices=sorted(LENGTH_UNITS), help="unit of x, y (default m; mm for atc-raw)")
    p.add_argument("--angle-unit", choices=ANGLE_UNITS, default="rad", help="unit of motion_angle (default rad)")
    p.add_argument(
        "--min-speed",
        type=_speed,
        default=DEFAULT_MIN_SPEED,
        help=f"rows slower than this (m/s) are people standing: left out, counted ({DEFAULT_MIN_SPEED:g}; 0: keep)",
    )


def _map_grid(occupancy, args, cell: float) -> Grid:
    """The grid of `cell`-metre cells from --origin (default: the map's) over the map, as `bff prior` makes it."""
    _, x1, _, y1 = occupancy.grid.extent
    origin = args.origin or occupancy.origin
    try:
        return Grid.covering(origin[0], origin[1], x1, y1, cell)
    except ValueError as err:
        raise ValueError(
            f"--map {args.map} (up to x {x1:g}, y {y1:g} m) from origin {origin[0]:g},{origin[1]:g} "
            f"with --cell {cell:g}: {err}"
        ) from None


def cmd_prior(args):
    occupancy = read_ros_map(args.map)
    grid = _map_grid(occupancy, args, args.cell)
    args.checkpoint, args.resolution = _prior_network(args.checkpoint, args.resolution)
    with _stderr_kept_on_failure():
        net, variables, meta = load_variables(_checkpoint_folder(args.checkpoint, args.resolution))
    source = {"map": str(args.map), "checkpoint": meta["checkpoint"], "epoch": meta["epoch"]}
    pm = prior_map(
        variables,
        net,
        occupancy,
        grid,
        args.resolution,
        cells=args.cells,
        unknown=args.unknown,
        progress=True,
        source=source,
    )
    written = [pm.save(args.out, alpha=args.alpha)]
    if args.png:
        written += _model_pngs(pm.prior, grid, occupancy, Path(args.out), f"prior, {args.resolution:g} m/px")
    if args.csv:
        written.append(export_csv(load_model(args.out), args.csv))
    return written


def _prior_network(checkpoint: str | None, resolution: float | None) -> tuple[str, float]:
    """(--checkpoint, --resolution) with the defaults filled in: the best shipped set, at its best resolution."""
    if checkpoint is None:
        name, best, why = rundir.default_pretrained()
        checkpoint = f"{rundir.PRETRAINED_PREFIX}{name}"
        print(f"--checkpoint: {checkpoint} ({why}; bff pretrained lists the sets)")
        if resolution is None:
            print(f"--resolution: {best:g} m/px (that set's best)")
            return checkpoint, best
        return checkpoint, resolution
    if resolution is not None:
        _warn_if_named_otherwise(checkpoint, resolution)
        return checkpoint, resolution
    if not checkpoint.startswith(rundir.PRETRAINED_PREFIX):
        raise ValueError(
            f"--resolution is required with a checkpoint folder ({checkpoint}): the m/px it was trained at"
        )
    best, _ = rundir.best_resolution(rundir.run_dir(checkpoint))
    print(f"--resolution: {best:g} m/px ({checkpoint}'s best; bff pretrained lists them)")
    return checkpoint, best


def _warn_if_named_otherwise(checkpoint: str, resolution: float) -> None:
    """A run's priors/<resolution>/ folder used at another --resolution is most likely a mistake."""
    folder = Path(checkpoint)
    folder = folder.parent if folder.name == "checkpoints" else folder
    try:
        named = float(folder.name)
    except ValueError:
        return
    if folder.parent.name == "priors" and not math.isclose(named, resolution):
        warnings.warn(
            f"--resolution {resolution:g} m/px, but {folder} is a run's network for {named:g} m/px", stacklevel=2
        )


def _checkpoint_folder(checkpoint: str, resolution: float) -> str | Path:
    """A checkpoint folder as given, or the one of a shipped set (`pretrained:<name>`) at `resolution`."""
    if not checkpoint.startswith(rundir.PRETRAINED_PREFIX):
        return checkpoint
    run = rundir.run_dir(checkpoint)
    folders = run.prior_dirs()
    if resolution not in folders:
        raise ValueError(
            f"--checkpoint {checkpoint}: no prior at --resolution {resolution:g}; "
            f"it has {', '.join(f'{r:g}' for r in folders)} m/px (bff pretrained lists them)"
        )
    return folders[resolution]


def _training_data(source: dict) -> str:
    if source.get("kind") == "real":
        hours = f", hours {source['train_hours']}" if "train_hours" in source else ""
        return f"real: {source.get('dataset', source.get('path', '?')).split(' (')[0]}{hours}"
    if source.get("kind") == "corpus":
        atc = f" + real ATC hours {source['atc']['hours']}" if "atc" in source else ""
        return f"corpus of {len(source.get('train_buildings', []))} buildings{atc}"
    return str(source.get("kind", "?"))


def _resolution_text(resolution: float, scales) -> str:
    """ "0.4", or for a multi-scale network "0.4, 0.8, 1.6 (one network)"."""
    if list(scales) == [1]:
        return f"{resolution:g}"
    return ", ".join(f"{resolution * m:g}" for m in scales) + " (one network)"


def cmd_pretrained(args):
    rows = []
    default = rundir.default_pretrained()
    for name in rundir.installed_sets():
        info = rundir.describe_pretrained(name)
        for resolution, score in info["scores"].items():
            transfer = score["transfer_percent"]
            rows.append(
                [
                    f"{rundir.PRETRAINED_PREFIX}{name}" + (" (default)" if default[:2] == (name, resolution) else ""),
                    _training_data(info["data_source"]),
                    str(info["preset"]),
                    _resolution_text(resolution, info["scales"]),
                    str(score["epochs"]),
                    f"{score['val_loss']:.5f} (epoch {score['epoch']})",
                    "" if transfer is None else f"{transfer:.1f}",
                ]
            )
    scenes = ", ".join(rundir.UNSEEN_REAL_SCENES)
    header = ["set", "training data", "preset", "m/px", "epochs", "best validation MSE", f"mean % at n = 0 ({scenes})"]
    print(markdown_table(header, rows), end="")
    print(f"default of bff prior and the transfer experiments: {default[0]} at {default[1]:g} m/px ({default[2]})")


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
    if args.period is None:
        extra = [f"--{o.replace('_', '-')}" for o in ("utc_offset", "period_alpha") if getattr(args, o) is not None]
        if extra:
            raise ValueError(f"{', '.join(extra)}: only with --period")
    model = load_model(args.prior)
    tracks = _read_tracks(args)
    occupancy = read_ros_map(args.map) if args.png and args.map else None  # read before anything is written
    before = model.n_observations
    origin = "a prior" if before == 0 else f"a posterior with {before:,} observations already in"
    print(f"{args.prior}: {origin}, alpha {_alpha_text(model.dirichlet.alpha)}")
    counts = np.asarray(transition_counts(model.grid, tracks.x, tracks.y, tracks.motion_angle, model.k))
    n_inside = int(counts.sum())
    if n_inside == 0:
        raise _off_grid(args, tracks, model.grid)
    try:
        updated = model.dirichlet.update(counts)
    except ValueError as err:
        raise ValueError(f"{args.tracks}: cannot add its counts to {args.prior}: {err}") from None
    total = before + n_inside
    people = _people_after(model, tracks, args)
    if args.fit_alpha:
        updated = updated.with_alpha(fit_alpha(updated.prior, updated.counts))
        how = f"refitted by empirical Bayes on all {total:,} observations"
    elif args.fit_alpha_people:
        updated, global_alpha = _effective_alpha(updated, people)
        how = (
            f"alpha {global_alpha:.4g} fitted on effective counts (each person once per cell), "
            "stored per cell as alpha N / P"
        )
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
        "dropped_slow": tracks.n_slow,
        "min_speed": args.min_speed,
        "alpha": np.asarray(updated.alpha).tolist(),
        "alpha_fitted": "counts" if args.fit_alpha else "people" if args.fit_alpha_people else False,
    }
    earlier = model.provenance.get("updates", [])
    provenance = model.provenance | {"updates": [*(earlier if isinstance(earlier, list) else [earlier]), step]}
    cells = dict(model.cells) | ({"people": people} if people is not None else {})
    save_model(args.out, updated, model.grid, provenance, cells=cells)
    print(
        f"alpha {_alpha_text(updated.alpha)} ({how}); {n_inside:,} of {len(tracks):,} observations on the grid; "
        f"{total:,} in the posterior"
    )
    written = [Path(args.out)]
    if args.period is not None:
        written += _update_periods(args, model, tracks, updated.alpha, step)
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
        undefined = int((~np.isfinite(entropy) | ~np.isfinite(gain) | ~np.isfinite(variance)).sum())
        if undefined:
            warnings.warn(
                f"{out.stem}_uncertainty.png: entropy or information gain undefined in {undefined} of {entropy.size} "
                "cells, left blank (a direction with no count and alpha * prior = 0 makes the Dirichlet improper)",
                stacklevel=1,
            )
        fig = plots.uncertainty_figure(variance, entropy, gain, model.grid, occupancy)
        written.append(plots.save_figure(fig, out.with_name(out.stem + "_uncertainty.png")))
    if args.csv:
        written.append(export_csv(load_model(args.out), args.csv))
    return written


def _period_seconds(text: str) -> float:
    """Seconds of a --period: "hour" or "<N>min" (N minutes dividing the day)."""
    if text == "hour":
        return HOUR_S
    match = re.fullmatch(r"(\d+)\s*min", text)
    if not match or int(match.group(1)) < 1 or 1440 % int(match.group(1)):
        raise argparse.ArgumentTypeError(
            f"expected hour or <N>min with N dividing the 1440 minutes of a day, got {text!r}"
        )
    return 60.0 * int(match.group(1))


def _period_text(text: str) -> str:
    _period_seconds(text)
    return text


def period_files(args) -> list[tuple[str, Path]]:
    """(local start, file) of every period of --period: OUT_<hh>.npz by the hour, OUT_<hhmm>.npz by minutes."""
    out, period_s = Path(args.out), _period_seconds(args.period)
    files = []
    for t in range(n_periods(period_s)):
        minutes = round(t * period_s / 60)
        label = f"{minutes // 60:02d}" if args.period == "hour" else f"{minutes // 60:02d}{minutes % 60:02d}"
        files.append((f"{minutes // 60:02d}:{minutes % 60:02d}", out.with_name(f"{out.stem}_{label}{out.suffix}")))
    return files


def _update_periods(args, model, tracks, alpha, step: dict) -> list[Path]:
    """One model per period with observations: Dir(alpha_t x all-day map) updated with the period's counts.

    The all-day map of a period is the --prior file (its counts included)
    updated with the tracks of every other period, at the all-day alpha.
    """
    period_s, offset_h = _period_seconds(args.period), args.utc_offset or 0.0
    try:
        index = period_index(tracks.time, period_s, offset_h * HOUR_S)
    except ValueError as err:
        raise ValueError(f"--tracks {args.tracks}: {err}") from None
    files = period_files(args)
    q = np.asarray(period_counts(model.grid, tracks.x, tracks.y, tracks.motion_angle, index, len(files), model.k))
    base = np.asarray(model.dirichlet.counts)
    maps = np.asarray(all_day_maps(model.dirichlet.prior, q, alpha, base), np.float32)
    present = np.flatnonzero(q.sum((1, 2, 3)) > 0)
    if args.period_alpha is not None:
        alphas = np.full(len(present), args.period_alpha)
    else:
        try:
            alphas = fit_period_alphas(maps[present], q[present])
        except ValueError as err:
            raise ValueError(f"--period {args.period}: cannot fit alpha_t by empirical Bayes: {err}") from None
    earlier = model.provenance.get("updates", [])
    earlier = earlier if isinstance(earlier, list) else [earlier]
    written, lines = [], []
    for t, alpha_t in zip(present, alphas):
        start, path = files[t]
        mask = index == t
        people = people_per_cell(model.grid, tracks.person_id[mask], tracks.x[mask], tracks.y[mask])
        dirichlet = DirichletMap.create(maps[t] / maps[t].sum(-1, keepdims=True), float(alpha_t), q[t])
        period = {
            "period": args.period,
            "start_local": start,
            "length_s": period_s,
            "utc_offset_h": offset_h,
            "alpha_t": float(alpha_t),
            "alpha_t_fitted": args.period_alpha is None,
            "all_day_map": f"{args.prior} updated with the tracks outside this period, alpha {_alpha_text(alpha)}",
            "observations_on_grid": int(q[t].sum()),
        }
        provenance = model.provenance | {"updates": [*earlier, step | {"period": period}]}
        save_model(path, dirichlet, model.grid, provenance, cells={"people": people})
        written.append(path)
        lines.append([start, f"{int(q[t].sum()):,}", f"{float(alpha_t):.4g}", path.name])
    how = "fitted by empirical Bayes" if args.period_alpha is None else "given by --period-alpha"
    print(f"--period {args.period} (UTC{offset_h:+g} h): {len(present)} periods with observations; alpha_t {how}")
    print(markdown_table(["period (local)", "observations", "alpha_t", "file"], lines), end="")
    out = Path(args.out)
    mine = {path.name for path in written}
    pattern = re.compile(rf"{re.escape(out.stem)}_(\d{{2}}|\d{{4}}){re.escape(out.suffix)}")
    stale = sorted(p.name for p in out.parent.glob("*") if pattern.fullmatch(p.name) and p.name not in mine)
    if stale:
        warnings.warn(
            f"--period: {', '.join(stale)} beside --out are not of this update (periods without observations "
            "in --tracks, or of another --period): left as they were",
            stacklevel=1,
        )
    return written


def _people_after(model, tracks, args) -> np.ndarray | None:
    """People seen per cell, the file's (a prior starts at none) plus the tracks'; None when the file
    holds counts without them (made before people were kept), which `--fit-alpha-people` refuses."""
    stored = model.cells.get("people")
    if stored is None and model.n_observations:
        if args.fit_alpha_people:
            raise ValueError(
                f"{args.prior}: holds {model.n_observations:,} observations but no people per cell (cell_people); "
                "--fit-alpha-people needs them: update the prior with all the tracks instead"
            )
        return None
    new = people_per_cell(model.grid, tracks.person_id, tracks.x, tracks.y)
    return (np.zeros(model.grid.shape, np.int32) if stored is None else np.asarray(stored, np.int32)) + new


def _effective_alpha(dirichlet, people) -> tuple:
    """The map with alpha fitted on effective counts, stored per cell as alpha N / P (the same posterior mean)."""
    counts = np.asarray(dirichlet.counts)
    alpha = fit_alpha(dirichlet.prior, effective_counts(counts, people))
    n = counts.sum(-1)
    per_cell = np.where(people > 0, alpha * n / np.maximum(people, 1), alpha).astype(np.float32)
    return dirichlet.with_alpha(per_cell), alpha


def _off_grid(args, tracks, grid: Grid) -> ValueError:
    """The error for tracks that all miss the grid, with both extents and a hint at the likely cause."""
    x0, x1, y0, y1 = grid.extent
    where = (
        f"x {tracks.x.min():.6g} to {tracks.x.max():.6g}, y {tracks.y.min():.6g} to {tracks.y.max():.6g} m"
        if len(tracks)
        else "no rows"
    )
    return ValueError(
        f"{args.tracks}: none of its {len(tracks)} observations lies on the model's grid "
        f"(tracks: {where}; grid: x {x0:g} to {x1:g}, y {y0:g} to {y1:g} m); "
        "another --length-unit (mm, cm), or tracks of another place?"
    )


def _is_cliff(path: str) -> bool:
    return Path(path).suffix.lower() in (".xml", ".csv")


def _evaluated_model(args):
    """(name, probabilities, grid, CLiFF-map or None) of --model: a model file, or a CLiFF-map on a --map grid."""
    grid_options = [f"--{o}" for o in ("map", "origin", "cell", "radius") if getattr(args, o) is not None]
    if not _is_cliff(args.model):
        if grid_options:
            raise ValueError(
                f"{', '.join(grid_options)}: only for a CLiFF-map --model (.xml or .csv); "
                f"{args.model} is a model file with its own grid"
            )
        model = load_model(args.model)
        return Path(args.model).name, model.probabilities, model.grid, None
    if args.map is None:
        raise ValueError(
            f"--model {args.model}: a CLiFF-map needs --map (the ROS map YAML whose grid it is put on, "
            "with --origin and --cell as in bff prior)"
        )
    cliff = read_cliff(args.model)
    grid = _map_grid(read_ros_map(args.map), args, 1.0 if args.cell is None else args.cell)
    radius = args.radius if args.radius is not None else default_radius(cliff, grid.resolution)
    probabilities = cliff_to_grid(cliff, grid, 8, radius)
    modelled = int((probabilities.sum(-1) > 0).sum())
    if not modelled:
        raise ValueError(f"--model {args.model}: {no_cell_modelled(cliff, grid, radius)}")
    print(
        f"{args.model}: CLiFF-map of {cliff.n_locations:,} locations ({cliff.n_components:,} components) on "
        f"{grid.shape[0]} x {grid.shape[1]} cells of {grid.resolution:g} m; {modelled:,} cells have a location "
        f"within {radius:g} m of their centre"
    )
    return Path(args.model).name, probabilities, grid, (cliff, radius)


def cmd_evaluate(args):
    name, probabilities, grid, cliff = _evaluated_model(args)
    tracks = _read_tracks(args)
    k = probabilities.shape[-1]
    xy = (tracks.x, tracks.y, tracks.motion_angle)
    report = likelihood_report(probabilities, grid, *xy, missing=args.missing)
    if report.n_outside == report.n_observations:
        raise _off_grid(args, tracks, grid)
    upper = likelihood_report(
        np.asarray(floor_field(transition_counts(grid, *xy, k))), grid, *xy, missing=args.missing
    ).value
    uniform = likelihood_report(np.asarray(uniform_prior(k, grid.shape)), grid, *xy, missing=args.missing).value
    pct = percent_of_range(report.value, uniform, upper)
    print(
        f"average likelihood L = {report.value:.4f} over {report.n_observations} observations "
        f"({report.n_outside} outside the grid, {report.n_no_model} in cells without a model; missing={args.missing})"
    )
    rows = [[name, f"{report.value:.4f}", f"{pct:.1f}", f"{uniform:.4f}", f"{upper:.4f}"]]
    if cliff is not None:
        cliff_map, radius = cliff
        nearest = observation_likelihood(cliff_map, *xy, k, radius, args.missing)
        print(
            f"each observation at its nearest location instead (within {radius:g} m): L = {nearest.value:.4f} "
            f"({nearest.n_no_model} without one)"
        )
        share = percent_of_range(nearest.value, uniform, upper)
        rows.append([f"{name} (nearest location per observation)", f"{nearest.value:.4f}", f"{share:.1f}", "", ""])
    print(markdown_table(["model", "L", "%", "uniform", "upper bound"], rows), end="")
    return report


def cmd_plot(args):
    model = load_model(args.model)
    if args.box is not None:
        x0, x1, y0, y1 = model.grid.extent
        bx0, by0, bx1, by1 = args.box
        if bx1 <= x0 or bx0 >= x1 or by1 <= y0 or by0 >= y1:
            raise ValueError(
                f"--box {bx0:g},{by0:g},{bx1:g},{by1:g}: lies outside the model's grid "
                f"(x {x0:g} to {x1:g}, y {y0:g} to {y1:g} m)"
            )
    occupancy = read_ros_map(args.map) if args.map else None
    fig = plots.map_of_dynamics_figure(
        {f"{Path(args.model).name} ({model.kind})": model.probabilities}, model.grid, occupancy, box=args.box
    )
    return [plots.save_figure(fig, args.out)]


EXPORT_FORMATS = ("csv", "cliff-xml", "cliff-csv")


def cmd_export(args):
    model = load_model(args.model)
    cliff_only = [
        f"--{o.replace('_', '-')}"
        for o in ("speed", "tracks", "angle_sigma", "speed_sigma")
        if getattr(args, o) is not None
    ]
    if args.to == "csv":
        if cliff_only:
            raise ValueError(f"{', '.join(cliff_only)}: only with --to cliff-xml or --to cliff-csv")
        return [export_csv(model, args.out)]
    wanted = ".xml" if args.to == "cliff-xml" else ".csv"
    if Path(args.out).suffix.lower() != wanted:
        raise ValueError(f"--out {args.out}: --to {args.to} writes a {wanted} file (readers tell the formats by it)")
    if args.speed is not None and args.tracks is not None:
        raise ValueError("--speed and --tracks: give one (a speed for every component, or the tracks' mean speeds)")
    speed: float | np.ndarray
    if args.tracks is not None:
        tracks = _read_tracks(args)
        try:
            speed = mean_speeds(model.grid, tracks.x, tracks.y, tracks.motion_angle, tracks.velocity, model.k)
        except ValueError as err:
            raise ValueError(f"--tracks {args.tracks}: {err}") from None
        how = f"mean speeds per cell and direction of {args.tracks}"
    else:
        speed = DEFAULT_SPEED if args.speed is None else args.speed
        how = f"{speed:g} m/s" + (
            "" if args.speed is not None else " (model files hold no speeds; --speed or --tracks)"
        )
    angle_sigma = DEFAULT_ANGLE_SIGMA if args.angle_sigma is None else args.angle_sigma
    speed_sigma = DEFAULT_SPEED_SIGMA if args.speed_sigma is None else args.speed_sigma
    observations = np.asarray(model.dirichlet.n_observations()) if model.n_observations else None
    cliff = cliff_from_probabilities(model.probabilities, model.grid, speed, angle_sigma, speed_sigma, observations)
    if args.to == "cliff-xml":
        written = write_cliff_xml(cliff, args.out, model.grid.resolution)
    else:
        written = write_cliff_csv(cliff, args.out)
    print(
        f"{args.model}: one component per direction bin in each of {int((model.probabilities.sum(-1) > 0).sum()):,} "
        f"cells; angle sigma {angle_sigma:.4g} rad (variance {angle_sigma**2:.4g} rad^2: read back, a bin keeps "
        f"{100 * (1 - bin_leak(angle_sigma, model.k)):.1f} % of its mass), speed {how}, speed sigma {speed_sigma:g} m/s"
    )
    return [written]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bff", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("prior", help="prior map of dynamics for an occupancy map, from a trained network")
    p.add_argument("--map", required=True, help="ROS map YAML")
    p.add_argument(
        "--checkpoint",
        help="a trained prior: its folder, e.g. bff_jax/pretrained/priors/1 (or its checkpoints/), "
        "or a shipped set, pretrained:atc-real, at --resolution (default: the shipped set with the highest "
        "mean %% at n = 0 on unseen real scenes; bff pretrained lists them)",
    )
    p.add_argument(
        "--resolution",
        type=_positive,
        help="network input resolution in m/px, as trained (required with a folder; default for a shipped set: "
        "its best)",
    )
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
    group.add_argument(
        "--fit-alpha-people",
        action="store_true",
        help="refit alpha on effective counts (each person once per cell; held out, the better fit on the "
        "simulated and ETH scenes), stored per cell",
    )
    p.add_argument("--out", required=True, help="posterior model file to write (.npz)")
    p.add_argument("--png", action="store_true", help="also write OUT.png and OUT_uncertainty.png")
    p.add_argument("--map", help="ROS map YAML drawn under the PNGs")
    p.add_argument("--csv", help="also export x, y, p0..p7 to this CSV")
    times = p.add_argument_group("time-of-day maps")
    times.add_argument(
        "--period",
        type=_period_text,
        help="also write one model per period of the day, OUT_<hh>.npz (hour) or OUT_<hhmm>.npz (<N>min), each "
        "a BFF whose prior is the all-day map (the posterior from the tracks outside the period)",
    )
    times.add_argument(
        "--utc-offset",
        type=_number(lambda v: -24 < v < 24, "expected hours between -24 and 24"),
        help="hours added to the tracks' times to get local time (ATC, Unix seconds in UTC: 9; default 0)",
    )
    times.add_argument(
        "--period-alpha",
        type=_non_negative,
        help="alpha_t of every period (default: fitted by empirical Bayes per period)",
    )
    p.set_defaults(run=cmd_update)

    p = sub.add_parser("evaluate", help="average likelihood of tracks under a model, and its Table I row")
    p.add_argument(
        "--model",
        required=True,
        help="a model file (.npz), or a CLiFF-map (.xml for mod_ros, .csv for CLiFF-LHMP) on the grid of --map",
    )
    _add_tracks_args(p)
    p.add_argument("--missing", choices=MISSING_POLICIES, default="uniform")
    cliff = p.add_argument_group("a CLiFF-map --model")
    cliff.add_argument("--map", help="ROS map YAML whose grid the CLiFF-map is put on, as bff prior makes it")
    cliff.add_argument("--cell", type=_positive, help="grid cell size in metres (1.0)")
    cliff.add_argument("--origin", type=_pair, help="grid origin 'x,y' in metres (default: the map's origin)")
    cliff.add_argument(
        "--radius",
        type=_positive,
        help="a cell takes the CLiFF location nearest its centre within this many metres, else it has no model "
        f"(default {RADIUS_OF_SPACING:g} x the spacing of the locations, at least half a cell's diagonal)",
    )
    p.set_defaults(run=cmd_evaluate)

    p = sub.add_parser("plot", help="arrows of a model over its map")
    p.add_argument("model")
    p.add_argument("--map", help="ROS map YAML")
    p.add_argument("--out", required=True, help="PNG to write")
    p.add_argument(
        "--box", type=_box, help="x_min,y_min,x_max,y_max in metres (--box=-5,-5,5,5 when x_min is negative)"
    )
    p.set_defaults(run=cmd_plot)

    p = sub.add_parser("pretrained", help="the prior sets shipped with the package, with their training and scores")
    p.set_defaults(run=cmd_pretrained)

    p = sub.add_parser(
        "export", help="a model as CSV (x, y, n, p0..p7 per cell) or as a CLiFF-map (mod_ros XML, CLiFF-LHMP CSV)"
    )
    p.add_argument("model")
    p.add_argument("--out", required=True)
    p.add_argument(
        "--to",
        choices=EXPORT_FORMATS,
        default="csv",
        help="csv (default): x, y, n, p0..p7 per cell; cliff-xml: the mod_ros XML; cliff-csv: the CLiFF-LHMP CSV "
        "(a location per cell, a component per direction bin weighted by its probability)",
    )
    p.add_argument("--speed", type=_speed, help=f"mean speed of every CLiFF component, m/s ({DEFAULT_SPEED:g})")
    p.add_argument(
        "--angle-sigma",
        type=_positive_angle,
        help=f"angular standard deviation of the CLiFF components, rad (pi/16 = {DEFAULT_ANGLE_SIGMA:.4f}: 95 %% "
        "of a bin's mass stays in it)",
    )
    p.add_argument(
        "--speed-sigma",
        type=_positive_speed,
        help=f"speed standard deviation of the components, m/s ({DEFAULT_SPEED_SIGMA:g})",
    )
    _add_tracks_args(p, required=False, purpose="tracks whose mean speed per cell and direction the components take")
    p.set_defaults(run=cmd_export)
    return parser


def _terminate(signum, frame):
    """SIGTERM as an exception, so that every open atomic write removes its temporary on the way out."""
    raise SystemExit(128 + signum)


_PNG_SUFFIXES = {"prior": ("_directions.png",), "update": ("_uncertainty.png",)}
_INPUTS = ("tracks", "map", "model", "checkpoint", "prior")
_NAME_MAX = 255  # bytes in one file or folder name on Linux, macOS and Windows file systems


def _inputs(args) -> dict[str, str]:
    """Real path -> the option naming it, for every file the command reads (a map's image included)."""
    inputs = {_same_file_key(v): f"--{name}" for name in _INPUTS if (v := getattr(args, name, None)) is not None}
    image = map_image_path(args.map) if getattr(args, "map", None) else None
    if image is not None:
        inputs.setdefault(_same_file_key(image), f"the image of --map {args.map}")
    return inputs


def planned_outputs(args) -> list[tuple[str, Path]]:
    """(option, path) of every file the command will write: --out, --csv and the PNGs --png adds beside --out."""
    outputs = [(f"--{option}", Path(v)) for option in ("out", "csv") if (v := getattr(args, option, None)) is not None]
    if getattr(args, "period", None) is not None:
        outputs += [("--period", path) for _, path in period_files(args)]
    if getattr(args, "png", False):
        out = Path(args.out)
        names = [out.with_suffix(".png"), *(out.with_name(out.stem + s) for s in _PNG_SUFFIXES[args.command])]
        outputs += [("--png", p) for p in names]
    return outputs


@contextlib.contextmanager
def _stderr_kept_on_failure():
    """Hold what is written to stderr while reading a checkpoint; on success pass it on, on failure keep holding.

    A damaged checkpoint makes orbax fail with reads still in flight, and
    those print tracebacks (from other threads, also after the error) that
    say nothing the command's one error line does not; `main` puts stderr
    back after it printed that line.
    """
    real = sys.stderr
    sys.stderr = held = io.StringIO()
    yield  # an exception leaves here, with stderr still held
    sys.stderr = real
    real.write(held.getvalue())


def check_outputs(args) -> None:
    """ValueError naming the option unless every output can be written as a file, and no two outputs, nor an
    output and an input, are one file (--out may be the --prior of an update: the file is read first).

    Writability is tried, not guessed: a temporary file is made and removed in each output's folder (or the
    nearest folder that exists), which also catches names too long for the file system.
    """
    inputs = _inputs(args)
    seen: dict[str, str] = {}
    for option, path in planned_outputs(args):
        key = _same_file_key(path)
        in_place = option == "--out" and inputs.get(key) == "--prior"  # an update in place: read first, then replaced
        if key in seen or (key in inputs and not in_place):
            raise ValueError(f"{option} {path}: is also {seen.get(key) or inputs[key]}; name another file")
        seen[key] = option
        try:
            _check_writable(option, path)
        except OSError as err:  # e.g. a folder name too long for the file system
            raise ValueError(f"{option} {path}: cannot write there: {err.strerror or err}") from None


def _check_writable(option: str, path: Path) -> None:
    too_long = [part for part in path.parts if len(os.fsencode(part)) > _NAME_MAX]
    if too_long:
        raise ValueError(
            f"{option} {path}: a name of {len(os.fsencode(too_long[0]))} bytes, more than the {_NAME_MAX} "
            "a file or folder name may have"
        )
    if path.is_dir():
        raise ValueError(f"{option} {path}: is a folder; name a file")
    folder = next((p for p in path.absolute().parents if p.exists()), Path("/"))
    if not folder.is_dir():
        raise ValueError(f"{option} {path}: cannot write into {folder}: not a folder")
    trial = path if folder == path.absolute().parent else folder / "x"
    try:
        fd, tmp = tempfile.mkstemp(prefix=temp_prefix(trial), suffix=".tmp", dir=folder)
    except OSError as err:
        raise ValueError(f"{option} {path}: cannot write into {folder}: {err.strerror or err}") from None
    os.close(fd)
    os.unlink(tmp)


def _same_file_key(path) -> str:
    """One spelling per file: symbolic links, '..' and relative paths resolved."""
    return os.path.realpath(path)


@contextlib.contextmanager
def all_or_nothing(paths: list[Path]):
    """On any failure, put back what the outputs were before the command: files it created are removed,
    files it replaced (an update in place, an earlier result) are restored from a hard link made first."""
    backups: dict[Path, Path | None] = {}
    for path in paths:
        backup = None
        if path.is_file():
            backup = path.with_name(f"{temp_prefix(path)}{os.getpid()}.backup")
            try:
                os.link(path, backup)
            except OSError:  # a file system without hard links: a copy
                shutil.copy2(path, backup)
        backups[path] = backup
    try:
        yield
    except BaseException:
        for path, backup in backups.items():
            if backup is None:
                path.unlink(missing_ok=True)
            elif path.exists() and os.path.samefile(path, backup):
                backup.unlink()  # never replaced (rename onto another link of the same file would do nothing)
            else:
                os.replace(backup, path)
        raise
    else:
        for backup in backups.values():
            if backup is not None:
                backup.unlink(missing_ok=True)


def _output_option(args, filename) -> str:
    """The option whose output an OSError's file (or its temporary) belongs to, for the message."""
    name = Path(filename or "").name
    for option, path in planned_outputs(args):
        if name == path.name or name.startswith(f".{path.name}."):
            return f"{option} {path}"
    return str(filename or "")


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"bff: warning: {message}", file=sys.stderr)


def main(argv=None, mute_after_failure: bool = False) -> int:
    """Run one `bff` command; 0 on success, 2 (one line on stderr) on bad input, 130 on Ctrl-C.

    With `mute_after_failure` (the console script), stderr stays muted after
    a failure's line, for the background noise `_stderr_kept_on_failure`
    describes; otherwise it is put back as it was.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    stderr = sys.stderr
    code = 2
    previous = signal.signal(signal.SIGTERM, _terminate)  # so that half-written temporaries are removed
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning  # catch_warnings restores it
            check_outputs(args)
            with all_or_nothing([path for _, path in planned_outputs(args)]):
                result = args.run(args)
        code = 0
    except ValueError as err:
        print(f"bff {args.command}: {err}", file=stderr)
    except OSError as err:  # a file system error the checks could not foresee (disk full, permissions changed)
        print(f"bff {args.command}: {_output_option(args, err.filename)}: {err.strerror or err}", file=stderr)
    except KeyboardInterrupt:
        print(f"bff {args.command}: interrupted; nothing written", file=stderr)
        code = 130
    finally:
        signal.signal(signal.SIGTERM, previous)
        failed = sys.exc_info()[0] is not None or code != 0
        stderr.flush()
        sys.stderr = open(os.devnull, "w") if failed and mute_after_failure else stderr  # noqa: SIM115
    if code:
        return code
    if isinstance(result, list):
        print("wrote " + ", ".join(str(p) for p in result))
    return 0


def run() -> None:
    """The console script `bff`.

    After a failure or Ctrl-C the process ends at once (its temporaries are
    already removed): finalising the interpreter while XLA still compiles
    on other threads would abort with C++ runtime messages (exit 134).
    """
    code = main(sys.argv[1:], mute_after_failure=True)
    if code:
        sys.stdout.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    run()
