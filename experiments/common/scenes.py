"""The real scenes as evaluation environments, built the same way by every experiment that scores them.

Each is an `Environment` of `experiments.common.pipeline`; the folders are
those of `../shared/data` (thor/, ewap/, atc-20121024/).
"""

from __future__ import annotations

from pathlib import Path

from bff_jax.io import datasets, ewap, thor
from experiments.common.pipeline import Environment
from experiments.common.settings import Settings

THOR_DIR, EWAP_DIR, ATC_DIR = "thor", "ewap", "atc-20121024"
REAL_DIRS = (ATC_DIR, THOR_DIR, EWAP_DIR)  # the real scenes' folders under a data root


def missing_real_dirs(data_root: Path) -> list[str]:
    """The folders of `REAL_DIRS` that `data_root` lacks."""
    return [d for d in REAL_DIRS if not (data_root / d).is_dir()]


# The real ATC day: what any record built from it says of its source.
ATC_DATASET = "ATC pedestrian tracking (Brscic et al., IEEE THMS 2013)"
ATC_CITATION = (
    'D. Brščić, T. Kanda, T. Ikeda and T. Miyashita, "Person tracking in large public spaces using 3-D range '
    'sensors", IEEE Transactions on Human-Machine Systems 43(6), 522-534, 2013'
)
ATC_TERMS = "the ATC dataset is for research purposes only; its files are not redistributed here"
# Ground outside an ETH camera's view is unknown; treated as free, like ground outside a map.
EWAP_UNKNOWN_AS = 0.0
EWAP_CHUNK = 200  # observations per curve step: the ETH scenes hold 5,500 to 8,500 moving observations


def thor_environment(room: thor.Room, settings: Settings) -> Environment:
    """The room as an environment: grid from the map's origin, models from the first n in time order."""
    grid = datasets.floor_field_grid(room.occupancy, room.occupancy.origin, settings.grid_resolution)
    label = f"{room.name.upper().replace('THOR', 'THÖR')} (real lab room, unseen)"
    return Environment(room.name, label, room.occupancy, grid, room.tracks, room.tracks)


def ewap_environment(scene: ewap.Scene, settings: Settings) -> Environment:
    """An EWAP scene as an environment: moving observations only, grid from the map's origin."""
    tracks = ewap.moving(scene.tracks)
    grid = datasets.floor_field_grid(scene.occupancy, scene.occupancy.origin, settings.grid_resolution)
    name = scene.name.removeprefix("seq_")
    return Environment(name, f"{name} (ETH walking pedestrians, real)", scene.occupancy, grid, tracks, tracks)


def unseen_real_scenes(data_root: Path, settings: Settings) -> dict[str, tuple[Environment, float]]:
    """thor3, eth and hotel: scene -> (environment, the `unknown` value its priors are mapped with)."""
    room = thor.load_room(data_root / THOR_DIR, settings.min_speed)
    envs = {"thor3": (thor_environment(room, settings), 1.0)}
    for name in ewap.SCENE_NAMES:
        scene = ewap.load_scene(data_root / EWAP_DIR, f"seq_{name}")
        envs[name] = (ewap_environment(scene, settings), EWAP_UNKNOWN_AS)
    return envs
