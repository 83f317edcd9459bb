"""THÖR runs as the public CLiFF-LHMP code pre-processes them: one map and headerless CSV runs in a folder.

<data-dir>/<map>.yaml (+ its image)      one ROS map of the room (.yml too)
<data-dir>/*.csv                          headerless time, person_id, x, y, velocity, motion_angle (s, m, m/s, rad)
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from bff_jax.errors import FormatError
from bff_jax.io.maps import OccupancyMap, read_ros_map
from bff_jax.io.tracks import DEFAULT_MIN_SPEED, Tracks, read_headerless_csv

LAYOUT = (
    "expected layout under the data folder: one ROS map (<name>.yaml + its image), one or more headerless CSV "
    "runs (*.csv: time, person_id, x, y, velocity, motion_angle in s, m, m/s, rad)"
)


@dataclasses.dataclass(frozen=True)
class Room:
    """A THÖR room: its map and its runs.

    Attributes:
      name: the map's file stem (e.g. "thor3").
      occupancy: the map.
      tracks: every run, run after run (files in name order), each in time
        order (stable; runs count time from their own start), person ids
        renumbered per run from the previous run's largest + 1 (the first
        run's from 0) so that runs share none.
      files: the CSV file names, in that order.
    """

    name: str
    occupancy: OccupancyMap
    tracks: Tracks
    files: tuple[str, ...]


def load_room(data_dir: str | Path, min_speed: float = DEFAULT_MIN_SPEED) -> Room:
    """The room of a THÖR folder; ValueError naming the folder when the layout is not there."""
    folder = Path(data_dir)
    if not folder.is_dir():
        what = "is a file, not a folder" if folder.exists() else "no such folder"
        raise FormatError(f"{folder}: {what}; {LAYOUT}")
    maps = sorted(p for p in folder.iterdir() if p.suffix in (".yaml", ".yml"))
    runs = sorted(p for p in folder.iterdir() if p.suffix == ".csv" or p.name.endswith(".csv.gz"))
    if len(maps) != 1:
        found = ", ".join(p.name for p in maps) or "none"
        raise FormatError(f"{folder}: expected one map YAML, found {found}; {LAYOUT}")
    if not runs:
        raise FormatError(f"{folder}: no CSV runs; {LAYOUT}")
    parts, offset = [], 0
    for path in runs:
        tracks = read_headerless_csv(path, min_speed=min_speed)
        tracks = tracks[np.argsort(tracks.time, kind="stable")]
        ids = tracks.person_id - tracks.person_id.min() + offset
        offset = int(ids.max()) + 1
        parts.append(dataclasses.replace(tracks, person_id=ids))
    return Room(maps[0].stem, read_ros_map(maps[0]), Tracks.concatenate(parts), tuple(p.name for p in runs))
