"""The published BFF data layout, and the embedded simulated scenes that follow it.

<data-dir>/ATC/localization_grid.yaml (+ image)
<data-dir>/ATC/subsampled/atc-<day>_5.csv[.gz]     x, y in millimetres
<data-dir>/KTH_track/map.yaml (+ image)
<data-dir>/KTH_track/kth_trajectory_data.csv[.gz]  x, y in metres
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

from bff_jax._checks import real_array
from bff_jax._files import read_json
from bff_jax.errors import FormatError
from bff_jax.grid import Grid
from bff_jax.io.maps import OccupancyMap, check_occupancy, read_ros_map
from bff_jax.io.tracks import DEFAULT_MIN_SPEED, Tracks, read_atc_subsampled, read_kth_csv

ATC_TRAIN_DAY = "20121114"  # the paper's ATC-W (a Wednesday)
ATC_TEST_DAY = "20121118"  # the paper's ATC-S (a Sunday)
ATC_GRID_ORIGIN = (-42.0, -40.0)
KTH_GRID_ORIGIN = (-58.9, -30.75)
SCENES_INFO = "scenes.json"

LAYOUT = (
    "expected layout under the data folder: ATC/localization_grid.yaml (+ its image), "
    "ATC/subsampled/atc-<day>_5.csv or .csv.gz (x, y in mm), KTH_track/map.yaml (+ its image), "
    "KTH_track/kth_trajectory_data.csv or .csv.gz (x, y in m)"
)


def default_data_dir() -> Path:
    """The simulated scenes shipped inside the package."""
    return Path(str(importlib.resources.files("bff_jax") / "data"))


def _require(path: Path) -> Path:
    if path.is_file():
        return path
    gz = path.with_name(path.name + ".gz")
    if gz.is_file():
        return gz
    raise FormatError(f"missing file {path} (or {gz.name}); {LAYOUT}")


def atc_map_path(data_dir: str | Path) -> Path:
    return _require(Path(data_dir) / "ATC" / "localization_grid.yaml")


def atc_day_path(data_dir: str | Path, day: str) -> Path:
    return _require(Path(data_dir) / "ATC" / "subsampled" / f"atc-{day}_5.csv")


def kth_map_path(data_dir: str | Path) -> Path:
    return _require(Path(data_dir) / "KTH_track" / "map.yaml")


def kth_tracks_path(data_dir: str | Path) -> Path:
    return _require(Path(data_dir) / "KTH_track" / "kth_trajectory_data.csv")


def load_atc_map(data_dir: str | Path) -> OccupancyMap:
    return read_ros_map(atc_map_path(data_dir))


def load_atc_day(data_dir: str | Path, day: str, min_speed: float = DEFAULT_MIN_SPEED) -> Tracks:
    return read_atc_subsampled(atc_day_path(data_dir, day), min_speed=min_speed)


def load_kth_map(data_dir: str | Path) -> OccupancyMap:
    return read_ros_map(kth_map_path(data_dir))


def load_kth_tracks(data_dir: str | Path, min_speed: float = DEFAULT_MIN_SPEED) -> Tracks:
    return read_kth_csv(kth_tracks_path(data_dir), min_speed=min_speed)


def floor_field_grid(occupancy: OccupancyMap, origin: tuple[float, float], resolution: float = 1.0) -> Grid:
    """The grid from `origin` to the map's far corner (its top right), at least one cell: the part of the map
    left of or below `origin` is not covered (ATC's grid starts at (-42, -40) m, inside its map)."""
    check_occupancy(occupancy)
    origin = tuple(real_array(origin, "origin", shape=(2,)))
    _, x1, _, y1 = occupancy.grid.extent
    return Grid.covering(
        origin[0], origin[1], max(x1, origin[0] + resolution), max(y1, origin[1] + resolution), resolution
    )


def scenes_info(data_dir: str | Path) -> dict | None:
    """The metadata of simulated scenes (seeds, demand, counts), None for real data."""
    path = Path(data_dir) / SCENES_INFO
    return read_json(path, "the scenes' metadata") if path.is_file() else None
