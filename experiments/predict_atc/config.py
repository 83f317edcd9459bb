"""predict_atc's configuration: the day's hours, the maps, the step's settings and the peer client."""

from __future__ import annotations

import dataclasses

from bff_jax.errors import ConfigError
from bff_jax.predict.rollout import WALLS
from experiments.common.prediction import check_peer, check_prediction


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config:
    """Where will an ATC afternoon shopper be, 1 to 60 s after their first 8 rows (1 Hz)? Maps from the
    morning's people or from the prior alone, against constant velocity and the published client.

    Attributes:
      shared: the folder with atc-20121024/ (and cliff/atc-20121024-cliff.csv for the peer's map).
      map_hours: the hours whose people (train and test files) make the morning maps.
      tune_hours: the hours whose test files' people choose the steps (sharpening, beta, walls rule and, over
        locations, the choice rule) from sharpen_grid, beta_grid, walls_grid and both choice rules; they are in
        no map and not predicted.
      test_hours: the hours whose test files give the people predicted; people: how many of them (drawn at
        random by `seeds[0]`; 0: all).
      priors: BFF prior sets (the first also makes the morning posterior).
      observe, horizon, samples, dt, beta: the client's settings (rows, seconds, futures, seconds a step,
        the turning kernel); alpha: the posterior's concentration.
      seeds: sampling seeds (the tables give their mean and spread).
      peer, peer_python: the client's folder (../shared/peers) and a Python with its packages; none: no peer.
      radius: the client's search radius (the paper's ATC setting 1; the client compares it with a squared
        distance, so bff_jax's client step reaches sqrt(radius) metres).
      progress: progress lines.
    """

    shared: str | None = None
    map_hours: tuple[int, ...] = (9, 10, 11)
    tune_hours: tuple[int, ...] = (12,)
    test_hours: tuple[int, ...] = (13, 14, 15, 16, 17, 18, 19, 20)
    people: int = 0
    priors: tuple[str, ...] = ("pretrained:general", "pretrained:corpus")
    observe: int = 8
    horizon: float = 60.0
    samples: int = 20
    dt: float = 1.0
    beta: float = 1.0
    alpha: float = 5.0
    seeds: tuple[int, ...] = (0, 1, 2)
    sharpen_grid: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0)
    beta_grid: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0, 8.0)
    walls_grid: tuple[str, ...] = ("none", "resample")
    peer: str | None = None
    peer_python: str | None = None
    radius: float = 1.0
    progress: bool = True

    def __post_init__(self):
        hours = (self.map_hours, self.tune_hours, self.test_hours)
        if len(set().union(*hours)) < sum(len(h) for h in hours):
            raise ConfigError(
                "map_hours, tune_hours, test_hours: an hour may be in one of them only (the maps or the steps would "
                "see the people)"
            )
        if not all(hours) or not self.priors or not self.seeds:
            raise ConfigError("map_hours, tune_hours, test_hours, priors, seeds: at least one each")
        if any(seed < 0 for seed in self.seeds):
            raise ConfigError(f"seeds: sampling seeds are whole numbers >= 0, got {self.seeds}")
        if not self.walls_grid or any(w not in WALLS for w in self.walls_grid):
            raise ConfigError(f"walls_grid: one or more of {', '.join(WALLS)}, got {self.walls_grid}")
        if self.people < 0:
            raise ConfigError(f"people: 0 (all) or more, got {self.people}")
        if (self.peer is None) != (self.peer_python is None):
            raise ConfigError("peer, peer_python: give both (the client's folder and a Python to run it) or neither")
        if self.peer is not None and self.peer_python is not None:
            check_peer(self.peer, self.peer_python)
        check_prediction(self)


DEFAULT_PRESET = "default"


def presets() -> dict[str, Config]:
    """default: every afternoon person, three seeds; test: 20 people of one hour, 4 samples, to 20 s."""
    return {
        "default": Config(),
        "test": Config(
            map_hours=(9,),
            test_hours=(13,),
            people=20,
            walls_grid=("none",),
            priors=("pretrained:corpus",),
            horizon=20.0,
            samples=4,
            seeds=(0,),
            sharpen_grid=(1.0, 2.0),
            beta_grid=(1.0,),
        ),
    }
