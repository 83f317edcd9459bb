"""Argument types and the option groups several commands share (tracks, the grid of a map)."""

from __future__ import annotations

import argparse
import math
import warnings
from pathlib import Path

from bff_jax.defaults import (
    ANGLE_UNITS,
    DEFAULT_MIN_SPEED,
    LENGTH_UNITS,
    MAX_ALPHA,
    MAX_SPEED,
    TRACK_FORMATS,
    LengthUnit,
)
from bff_jax.errors import ConfigError, InputError

WALKING_AT_MOST = 10.0  # m/s: a median speed above it is no crowd's walking
MOVING_AT_LEAST = 0.01  # m/s: one below it is people standing, or a velocity divided by a length unit
ROWS_APART_AT_MOST = 60.0  # s: the median gap of a person's rows above it is no tracker's rate


def to_float(text: str) -> float:
    """float(text), without Python's digit separators: `0_5` is no number on the command line (float says 5)."""
    if "_" in text:
        raise ValueError(f"not a number: {text!r}")
    return float(text)


def to_int(text: str) -> int:
    """int(text), without digit separators."""
    if "_" in text:
        raise ValueError(f"not a whole number: {text!r}")
    return int(text)


def pair(text: str) -> tuple[float, float]:
    try:
        x, y = (to_float(v) for v in text.split(","))
    except ValueError:
        x = y = float("nan")
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"expected two finite numbers 'x,y' in metres, got {text!r}")
    return x, y


def suffixed(suffix: str, what: str):
    """An argparse type: a path ending in `suffix` (any case), else an error naming what the file is."""

    def parse(text: str) -> str:
        if Path(text).suffix.lower() != suffix:
            raise argparse.ArgumentTypeError(f"{text}: the {what} is {suffix}; name it {suffix}")
        return text

    return parse


def whole(minimum: int = 0):
    """An argparse type: a whole number >= `minimum`."""

    def parse(text: str) -> int:
        try:
            value = to_int(text)
        except ValueError:
            value = minimum - 1
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {minimum}, got {text!r}")
        return value

    return parse


def number(ok, requirement: str):
    """An argparse type: a finite float for which `ok` holds, else an error saying `requirement`."""

    def parse(text: str) -> float:
        try:
            value = to_float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and ok(value)):
            raise argparse.ArgumentTypeError(f"{requirement}, got {text!r}")
        return value + 0.0  # -0 is 0

    return parse


unit_interval = number(lambda v: 0 <= v <= 1, "expected a number from 0 to 1")


non_negative = number(lambda v: 0 <= v <= MAX_ALPHA, f"must be a number from 0 to {MAX_ALPHA:g}")


speed = number(lambda v: 0 <= v < MAX_SPEED, f"must be a number of m/s from 0 to below {MAX_SPEED:g}")


positive = number(lambda v: v > 0, "must be a positive number of metres")


positive_angle = number(lambda v: 0 < v <= 2 * math.pi, "must be a positive angle of radians, at most 2 pi")


positive_seconds = number(lambda v: v > 0, "must be a positive number of seconds")


positive_speed = number(lambda v: 0 < v < MAX_SPEED, f"must be a positive number of m/s, below {MAX_SPEED:g}")


def box(text: str) -> tuple[float, float, float, float]:
    try:
        values = tuple(to_float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(
            f"expected four finite numbers 'x_min,y_min,x_max,y_max' in metres, got {text!r}"
        )
    if not (values[0] < values[2] and values[1] < values[3]):
        raise argparse.ArgumentTypeError(f"x_min,y_min,x_max,y_max: each minimum below its maximum, got {text!r}")
    return values


_FOUND = {
    "curated": "a header: curated CSV",
    "headerless": "no header, 6 columns: time,person_id,x,y,velocity,motion_angle",
    "atc-raw": "no header, 8 columns: ATC raw (mm unless --length-unit)",
}


def add_tracks(
    p: argparse.ArgumentParser, required: bool = True, purpose: str = "track CSV", min_speed: float = DEFAULT_MIN_SPEED
) -> None:
    """--tracks and the options of how to read it (with an optional --tracks, their defaults are filled in by
    `read_tracks`, so that `track_options_without_tracks` can tell which were given)."""
    p.add_argument(
        "--tracks",
        required=required,
        help=f"{purpose}: with header time,person_id,x,y,velocity,motion_angle, headerless with those 6 columns, "
        "or ATC raw",
    )
    p.add_argument(
        "--format",
        choices=("auto", *TRACK_FORMATS),
        default="auto" if required else None,
        help="auto (default): a first line with a non-number is a header; else 6 columns headerless, 8 ATC raw",
    )
    p.add_argument(
        "--length-unit",
        choices=sorted(LENGTH_UNITS),
        help="unit of x, y, and of the velocity of headerless and atc-raw files (per second; default m, mm for "
        "atc-raw); a curated CSV's velocity is m/s",
    )
    p.add_argument(
        "--angle-unit",
        choices=ANGLE_UNITS,
        default="rad" if required else None,
        help="unit of motion_angle (default rad)",
    )
    p.add_argument(
        "--min-speed",
        type=speed,
        default=min_speed if required else None,
        help=f"rows slower than this (m/s) are people standing: left out, counted (default {min_speed:g}; "
        "0 keeps them)",
    )
    p.set_defaults(track_defaults={"format": "auto", "angle_unit": "rad", "min_speed": min_speed})


TRACK_OPTIONS = ("format", "length_unit", "angle_unit", "min_speed")


def track_options_without_tracks(args) -> ConfigError | None:
    """The error for options of how to read --tracks given without --tracks, None when there is none."""
    given = [f"--{o.replace('_', '-')}" for o in TRACK_OPTIONS if getattr(args, o) is not None]
    if args.tracks is None and given:
        return ConfigError(f"{', '.join(given)}: only with --tracks (they say how to read it)")
    return None


def read_tracks(args):
    """The --tracks file in its --format (auto: told by its first line), standing people left out and counted."""
    from bff_jax.io.tracks import detect_format, read_atc_raw_csv, read_curated_csv, read_headerless_csv

    readers = {"curated": read_curated_csv, "headerless": read_headerless_csv, "atc-raw": read_atc_raw_csv}
    for option, default in args.track_defaults.items():
        if getattr(args, option) is None:
            setattr(args, option, default)
    track_format = args.format
    if track_format == "auto":
        track_format = detect_format(args.tracks)
        print(f"{args.tracks}: {_FOUND[track_format]} (--format auto)")
    unit: LengthUnit = args.length_unit or ("mm" if track_format == "atc-raw" else "m")
    try:
        tracks = readers[track_format](args.tracks, unit, args.angle_unit, args.min_speed)
    except InputError as err:
        if args.format != "auto":
            raise
        told = f"read as {track_format} in {unit}, told by its first line: --format names another"
        raise type(err)(f"{err} ({told})") from None
    if tracks.n_slow:
        print(
            f"{args.tracks}: {tracks.n_slow:,} rows slower than --min-speed {args.min_speed:g} m/s left out (standing)"
        )
    _warn_speed_unit(args, tracks)
    return tracks


def warn_time_unit(args, tracks, why: str) -> None:
    """A warning where a person's rows are minutes apart: a time column in milliseconds; `why` says what the
    command takes the times for."""
    from bff_jax.predict.scores import sampling_interval

    try:
        step = sampling_interval(tracks)
    except InputError:
        return
    if step > ROWS_APART_AT_MOST:
        warnings.warn(
            f"--tracks {args.tracks}: a person's rows are a median of {step:.4g} s apart: times in milliseconds? {why}",
            stacklevel=2,
        )


def _warn_speed_unit(args, tracks) -> None:
    """A warning where the median speed is no walker's (people walk about 1.3 m/s): another unit's velocities."""
    import numpy as np

    known = tracks.velocity[np.isfinite(tracks.velocity)]
    median = float(np.median(known)) if known.size else 1.3
    if median > WALKING_AT_MOST:
        warnings.warn(
            f"{args.tracks}: its median speed is {median:.4g} m/s (people walk about 1.3): a velocity column in "
            f"mm/s or cm/s? --min-speed {args.min_speed:g} compares m/s",
            stacklevel=2,
        )
    elif median < MOVING_AT_LEAST:
        warnings.warn(
            f"{args.tracks}: its median speed is {median:.4g} m/s (people walk about 1.3): people standing, or "
            "m/s divided by --length-unit (headerless and ATC raw files take their velocity in that unit too)?",
            stacklevel=2,
        )


def map_grid(occupancy, args, cell: float):
    """The grid of `cell`-metre cells from --origin (default: the map's) over the map, as `bff prior` makes it."""
    from bff_jax.grid import Grid

    _, x1, _, y1 = occupancy.grid.extent
    origin = args.origin or occupancy.origin
    try:
        return Grid.covering(origin[0], origin[1], x1, y1, cell)
    except InputError as err:
        raise InputError(
            f"--map {args.map} (up to x {x1:g}, y {y1:g} m) from origin {origin[0]:g},{origin[1]:g} "
            f"with --cell {cell:g}: {err}"
        ) from None


def off_grid(args, tracks, grid) -> InputError:
    """The error for tracks that all miss the grid, with both extents and a hint at the likely cause."""
    x0, x1, y0, y1 = grid.extent
    where = (
        f"x {tracks.x.min():.6g} to {tracks.x.max():.6g}, y {tracks.y.min():.6g} to {tracks.y.max():.6g} m"
        if len(tracks)
        else "no rows"
    )
    return InputError(
        f"{args.tracks}: none of its {len(tracks)} observations lies on the model's grid "
        f"(tracks: {where}; grid: x {x0:g} to {x1:g}, y {y0:g} to {y1:g} m); "
        "another --length-unit (mm, cm), or tracks of another place?"
    )


def alpha_text(alpha) -> str:
    """A concentration for messages: one number, or the range of a per-cell one."""
    import numpy as np

    a = np.asarray(alpha)
    return f"{float(a):.4g}" if a.ndim == 0 else f"per cell {float(a.min()):.4g} to {float(a.max()):.4g}"


def model_pngs(probabilities, grid, occupancy, out, title: str) -> list:
    """OUT.png (arrows over the map) and OUT_directions.png (one panel per direction) of a model."""
    from bff_jax import plots

    arrows = plots.save_figure(
        plots.map_of_dynamics_figure({title: probabilities}, grid, occupancy), out.with_suffix(".png")
    )
    dirs = plots.save_figure(
        plots.directions_figure(probabilities, grid, title), out.with_name(out.stem + "_directions.png")
    )
    return [arrows, dirs]


def warn_if_apart(map_path, occupancy, grid) -> None:
    """Warn when --map and the model's grid share no area: another place, or another frame."""
    a, b = occupancy.grid.extent, grid.extent
    if not (a[0] < b[1] and b[0] < a[1] and a[2] < b[3] and b[2] < a[3]):
        warnings.warn(
            f"--map {map_path}: does not overlap the model's grid (map x {_span(a)}, grid x {_span(b)}): "
            "another place or frame?",
            stacklevel=3,
        )


def _span(extent) -> str:
    x0, x1, y0, y1 = extent
    return f"{x0:g}..{x1:g}, y {y0:g}..{y1:g}"
