"""Reading a corpus of buildings: per building a ROS map, floor-field counts at 1 m, tracks at 1 Hz and metadata.

<corpus>/corpus.json                   index: format, seed, buildings (name, family, role)
<corpus>/<name>/map.yaml + map.png      ROS map_server map, 0.05 m/px
<corpus>/<name>/counts.npz              counts (rows, cols, k) int32 at the tracker's rate, counts_1hz at 1 Hz,
                                        both of observations at least MIN_SPEED, on the 1 m grid from the map origin
<corpus>/<name>/tracks_1hz.csv.gz       test buildings only: curated CSV (metres), time order, each person's
                                        first observation in every second (`realism.resample_index`)
<corpus>/<name>/meta.json               family, role, seeds, demand, simulation report, realism at 1 Hz
"""

from __future__ import annotations

import dataclasses
import importlib.resources
from pathlib import Path

import numpy as np

from bff_jax._files import read_json
from bff_jax.errors import FormatError
from bff_jax.grid import Grid
from bff_jax.io.maps import OccupancyMap, read_ros_map
from bff_jax.io.model_file import read_npz
from bff_jax.io.tracks import DEFAULT_MIN_SPEED, Tracks, read_curated_csv

FORMAT = "bff-corpus-1"
INDEX = "corpus.json"
MAP_YAML = "map.yaml"
MAP_IMAGE = "map.png"
COUNTS = "counts.npz"
TRACKS = "tracks_1hz.csv.gz"
META = "meta.json"
MIN_SPEED = DEFAULT_MIN_SPEED
ROLES = ("train", "validation", "test")
TRACK_ROLES = ("test",)  # buildings whose tracks are kept (curves need them); the others keep counts only


@dataclasses.dataclass(frozen=True)
class Building:
    """One corpus building.

    Attributes:
      name, family, role: from the index ("train", "validation" or "test").
      occupancy: the map.
      grid: the 1 m floor-field grid from the map's origin.
      counts: (rows, cols, k) int32 at the simulated tracker's rate.
      counts_1hz: (rows, cols, k) int32 of the 1 Hz tracks.
      meta: the building's metadata.
      folder: where it lies.
    """

    name: str
    family: str
    role: str
    occupancy: OccupancyMap
    grid: Grid
    counts: np.ndarray
    counts_1hz: np.ndarray
    meta: dict
    folder: Path

    def tracks(self, min_speed: float = MIN_SPEED) -> Tracks:
        """The 1 Hz tracks in time order (people standing, below `min_speed`, left out and counted)."""
        if not (self.folder / TRACKS).is_file():
            raise FormatError(
                f"{self.folder}: no {TRACKS}; a corpus keeps tracks of its {', '.join(TRACK_ROLES)} buildings"
            )
        return read_curated_csv(self.folder / TRACKS, length_unit="m", min_speed=min_speed)


def default_corpus_dir() -> Path:
    """The corpus shipped inside the package."""
    return Path(str(importlib.resources.files("bff_jax") / "data" / "corpus"))


def read_index(corpus_dir: str | Path) -> dict:
    path = Path(corpus_dir) / INDEX
    if not path.is_file():
        raise FormatError(
            f"{corpus_dir}: no {INDEX}; not a corpus folder (make one with python -m experiments.make_corpus)"
        )
    index = read_json(path, "a corpus index")
    if not isinstance(index, dict):
        raise FormatError(f"{path}: a JSON {type(index).__name__}, not a corpus index (an object, format {FORMAT!r})")
    if index.get("format") != FORMAT:
        raise FormatError(f"{path}: format {index.get('format')!r:.60}, expected {FORMAT!r}")
    buildings = index.get("buildings", [])
    if not isinstance(buildings, list):
        raise FormatError(f"{path}: buildings must be a list of {{name, family, role}}, got {type(buildings).__name__}")
    names: set[str] = set()
    for i, entry in enumerate(buildings):
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str) or not entry["name"]:
            raise FormatError(f"{path}: building {i} must be an object with a name, got {entry!r:.60}")
        if Path(entry["name"]).name != entry["name"] or entry["name"] in (".", ".."):
            raise FormatError(f"{path}: building {entry['name']!r:.60} is not a folder name inside the corpus")
        if entry["name"] in names:
            raise FormatError(f"{path}: building {entry['name']!r:.60} is listed twice (one role a building)")
        names.add(entry["name"])
        if entry.get("role") not in ROLES:
            raise FormatError(
                f"{path}: building {entry['name']!r:.60} has role {entry.get('role')!r:.60}, not one of {ROLES}"
            )
    return index


def load_corpus(corpus_dir: str | Path, roles: tuple[str, ...] = ROLES) -> list[Building]:
    """The buildings of the given roles, in index order."""
    bad = [r for r in roles if r not in ROLES]
    if bad or isinstance(roles, str):
        raise FormatError(f"roles: each must be one of {', '.join(ROLES)}, got {roles!r}")
    index = read_index(corpus_dir)
    return [load_building(Path(corpus_dir) / e["name"], e["role"]) for e in index["buildings"] if e["role"] in roles]


def load_building(folder: str | Path, role: str | None = None) -> Building:
    folder = Path(folder)
    for name in (MAP_YAML, COUNTS, META):
        if not (folder / name).is_file():
            raise FormatError(f"{folder}: missing {name}")
    meta = read_json(folder / META, "a building's metadata")
    occupancy = read_ros_map(folder / MAP_YAML)
    try:
        g = meta["grid"]
        grid = Grid((float(g["origin"][0]), float(g["origin"][1])), float(g["resolution"]), tuple(g["shape"]))
        name, family = meta["name"], meta["family"]
        role = role or meta["role"]
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise FormatError(f"{folder / META}: no valid name, family, role and grid ({e!r:.100})") from None
    if not (isinstance(name, str) and isinstance(family, str) and role in ROLES):
        raise FormatError(
            f"{folder / META}: name and family must be text and role one of {', '.join(ROLES)}, got "
            f"{name!r:.40}, {family!r:.40}, {role!r:.40}"
        )
    (x0, x1, y0, y1), (mx0, mx1, my0, my1) = grid.extent, occupancy.grid.extent
    if not (x0 < mx1 and mx0 < x1 and y0 < my1 and my0 < y1):
        raise FormatError(f"{folder / META}: its grid ({grid.describe()}) does not overlap the map {MAP_YAML}")
    data = read_npz(folder / COUNTS, "building's counts file")
    missing = {"counts", "counts_1hz"} - set(data)
    if missing:
        raise FormatError(f"{folder / COUNTS}: missing arrays {sorted(missing)}")
    counts, counts_1hz = data["counts"], data["counts_1hz"]
    for label, c in (("counts", counts), ("counts_1hz", counts_1hz)):
        if c.shape[:2] != grid.shape or c.ndim != 3 or c.dtype != np.int32 or (c < 0).any():
            raise FormatError(
                f"{folder / COUNTS}: {label} must be non-negative int32 of shape {grid.shape} + (k,), "
                f"got {c.dtype} {c.shape}"
            )
    if counts.shape != counts_1hz.shape:
        raise FormatError(f"{folder / COUNTS}: counts {counts.shape} and counts_1hz {counts_1hz.shape} differ in k")
    return Building(
        name=name,
        family=family,
        role=role,
        occupancy=occupancy,
        grid=grid,
        counts=counts,
        counts_1hz=counts_1hz,
        meta=meta,
        folder=folder,
    )
