"""The ATC mall split per hour, as the public map-of-dynamics code distributes one day of it.

<data-dir>/localization_grid.yaml (+ its image)
<data-dir>/hourly/atc-<mmdd>-<h>_train.csv, atc-<mmdd>-<h>_test.csv    headerless, metres

Each file holds whole trajectories, grouped by person; the train and test
files of an hour share no person. Some hours lack a file (24 October 2012
has no hour-12 train file): loaders say which files they used and which
were missing.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np

from bff_jax.errors import FormatError
from bff_jax.io.maps import OccupancyMap, read_ros_map
from bff_jax.io.tracks import DEFAULT_MIN_SPEED, Tracks, read_headerless_csv
from bff_jax.trajectories import by_person_order

PARTS = ("train", "test")
MAP_FILE = "localization_grid.yaml"
LAYOUT = (
    "expected layout under the data folder: localization_grid.yaml (+ its image), "
    "hourly/atc-<mmdd>-<h>_train.csv and hourly/atc-<mmdd>-<h>_test.csv (headerless, x and y in m)"
)
_FILE = re.compile(r"atc-(\d{4})-(\d{1,2})_(train|test)\.csv(\.gz)?$")


def parse_hours(text: str, name: str = "hours") -> tuple[int, ...]:
    """Hours of the day from "9-14", "15,17" or "9-11,13": sorted, each once, in 0..23."""
    hours: set[int] = set()
    for part in str(text).split(","):
        part = part.strip()
        match = re.fullmatch(r"(\d{1,2})(?:\s*-\s*(\d{1,2}))?", part)
        if not match:
            raise FormatError(f"{name}: expected hours like 9-14 or 15,17, got {text!r}")
        first, last = int(match.group(1)), int(match.group(2) or match.group(1))
        if not 0 <= first <= last <= 23:
            raise FormatError(f"{name}: hours must run upwards within 0..23, got {part!r}")
        hours.update(range(first, last + 1))
    return tuple(sorted(hours))


def format_hours(hours) -> str:
    """The shortest "9-14" / "9-11,13" form of hours (sorted and made distinct first)."""
    runs: list[list[int]] = []
    for h in parse_hours_of(hours):
        if runs and h == runs[-1][-1] + 1:
            runs[-1].append(h)
        else:
            runs.append([h])
    return ",".join(f"{r[0]}-{r[-1]}" if len(r) > 1 else f"{r[0]}" for r in runs)


def hour_files(data_dir: str | Path) -> dict[tuple[int, str], Path]:
    """(hour, "train" | "test") -> file, for every hourly file of the folder."""
    _check_folder(data_dir)
    folder = Path(data_dir) / "hourly"
    if not folder.is_dir():
        raise FormatError(f"{folder}: no such folder; {LAYOUT}")
    found: dict[tuple[int, str], Path] = {}
    days = set()
    for path in sorted(folder.iterdir()):
        match = _FILE.match(path.name)
        if not match:
            continue
        key = (int(match.group(2)), match.group(3))
        if key[0] > 23:
            raise FormatError(f"{path}: hour {key[0]} is not an hour of the day (0..23)")
        if key in found:
            raise FormatError(f"{folder}: two files for hour {key[0]} {key[1]}: {found[key].name} and {path.name}")
        days.add(match.group(1))
        found[key] = path
    if len(days) > 1:
        raise FormatError(f"{folder}: files of several days ({', '.join(sorted(days))}); keep one day per folder")
    if not found:
        raise FormatError(f"{folder}: no atc-<mmdd>-<h>_<train|test>.csv files; {LAYOUT}")
    return found


@dataclasses.dataclass(frozen=True)
class HourlyTracks:
    """Tracks of some hours, in a fixed order, and where they came from.

    Attributes:
      tracks: the observations as whole trajectories: person after person,
        in order of first appearance when the files are read hour after hour
        (ascending) and, within an hour, in the order of the parts asked
        (train before test by default); each person's samples, from every
        file (a walk across the full hour lies in two files), together and in
        time order.
      files: the files read, in that order (names only).
      missing: "<h>_<part>" of the hours and parts asked for that have no file.
    """

    tracks: Tracks
    files: tuple[str, ...]
    missing: tuple[str, ...]


def load_hours(
    data_dir: str | Path,
    hours,
    parts: tuple[str, ...] = PARTS,
    min_speed: float = DEFAULT_MIN_SPEED,
) -> HourlyTracks:
    """The tracks of the given hours and parts ("train", "test"), in trajectory order; see `HourlyTracks`.

    Raises ValueError when none of the asked files exists or one is malformed.
    """
    if (
        not isinstance(parts, (tuple, list))
        or not parts
        or any(p not in PARTS for p in parts)
        or len(set(parts)) < len(parts)
    ):
        raise FormatError(f"parts: each of {', '.join(PARTS)} at most once, got {parts!r}")
    hours = parse_hours_of(hours)
    files = hour_files(data_dir)
    chunks, used, missing = [], [], []
    for hour in hours:
        for part in parts:
            path = files.get((hour, part))
            if path is None:
                missing.append(f"{hour}_{part}")
                continue
            chunks.append(read_headerless_csv(path, min_speed=min_speed))
            used.append(path.name)
    if not chunks:
        held = format_hours(sorted({h for h, part in files if part in parts})) or "none"
        raise FormatError(
            f"{Path(data_dir) / 'hourly'}: no file for hours {format_hours(hours)} ({'/'.join(parts)}); "
            f"it holds {'/'.join(parts)} files for hours {held}"
        )
    tracks = Tracks.concatenate(chunks)
    return HourlyTracks(tracks[by_person_order(tracks.person_id, tracks.time)], tuple(used), tuple(missing))


def parse_hours_of(hours) -> tuple[int, ...]:
    """Hours (ints in 0..23, or text like "9-14") as sorted distinct ints; ValueError otherwise."""
    if isinstance(hours, str):
        return parse_hours(hours)
    if not isinstance(hours, (list, tuple, range, np.ndarray)):
        raise FormatError(f"hours: a list of hours of the day (0..23) or text like 9-14, got {type(hours).__name__}")
    hours = list(hours)
    if any(isinstance(h, (bool, np.bool_)) or not isinstance(h, (int, float, np.integer, np.floating)) for h in hours):
        raise FormatError(f"hours: expected hours of the day (0..23), got {hours!r:.80}")
    values = [int(h) for h in hours if math.isfinite(h) and int(h) == h]
    if not values or len(values) != len(hours) or not all(0 <= h <= 23 for h in values):
        raise FormatError(f"hours: expected one or more whole hours in 0..23, got {hours!r}")
    return tuple(sorted(set(values)))


def _check_folder(data_dir: str | Path) -> None:
    if not Path(data_dir).is_dir():
        what = "is a file, not a folder" if Path(data_dir).exists() else "no such folder"
        raise FormatError(f"{data_dir}: {what}; {LAYOUT}")


def load_map(data_dir: str | Path) -> OccupancyMap:
    _check_folder(data_dir)
    path = Path(data_dir) / MAP_FILE
    if not path.is_file():
        raise FormatError(f"missing file {path}; {LAYOUT}")
    return read_ros_map(path)
