"""predict_thor3's configuration: the room, the maps, the step's settings and the peer client."""

from __future__ import annotations

import dataclasses

from bff_jax.errors import ConfigError, InputError
from bff_jax.io import registry
from experiments.common.prediction import check_peer, check_prediction


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config:
    """Where will each THÖR3 person be, 1 to 12 s after their first 8 rows? Maps of dynamics against constant
    velocity, the people scored never in the map that predicts them (but the prior's and the peer's own).

    Attributes:
      shared: the folder with thor/ (and cliff/thor3_cliff.csv for the peer's own map), e.g. ../shared/data.
      priors: BFF prior sets (pretrained:NAME or run folders), each at its best resolution; the first also
        makes the cross-fitted maps.
      observe, horizon, samples, dt, beta: the published client's settings (rows, seconds, futures, seconds a
        step, the turning kernel's parameter).
      alpha: the posteriors' concentration; folds: cross-fitting by people (each fold's map is built from
        every other person of the run).
      seeds: sampling seeds (the tables give their mean and spread).
      tune_on: registry scenes at the same rate whose people choose the step's settings (from the grids
        sharpen_grid and beta_grid, by mean ADE at 4.8, 8 and 10 s with each prior's map of them).
      confidence_half: the concentration at which a cell's map gets weight 1/2 against the heading.
      peer: the folder with run_cliff_lhmp.py (../shared/peers), and peer_python: a Python with its packages
        (a throwaway environment: numpy<2, pandas, scipy); none: no peer rows.
      radius: the peer's search radius (as it uses it).
      progress: progress lines.
    """

    shared: str | None = None
    priors: tuple[str, ...] = ("pretrained:general", "pretrained:corpus")
    observe: int = 8
    horizon: float = 12.0
    samples: int = 20
    dt: float = 0.4
    beta: float = 1.0
    alpha: float = 5.0
    folds: int = 10
    seeds: tuple[int, ...] = (0, 1, 2)
    tune_on: tuple[str, ...] = ("eth", "hotel", "ucy_zara")
    sharpen_grid: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0)
    beta_grid: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0, 8.0)
    confidence_half: float = 5.0
    peer: str | None = None
    peer_python: str | None = None
    radius: float = 0.5
    progress: bool = True

    def __post_init__(self):
        if self.folds < 2:
            raise ConfigError(f"folds: at least 2 (people are cross-fitted), got {self.folds}")
        if not self.priors or not self.tune_on:
            raise ConfigError("priors, tune_on: at least one each")
        if "thor3" in self.tune_on:
            raise ConfigError("tune_on: not thor3, the room predicted")
        if not self.seeds:
            raise ConfigError("seeds: at least one sampling seed")
        if any(seed < 0 for seed in self.seeds):
            raise ConfigError(f"seeds: sampling seeds are whole numbers >= 0, got {self.seeds}")
        if (self.peer is None) != (self.peer_python is None):
            raise ConfigError("peer, peer_python: give both (the client's folder and a Python to run it) or neither")
        if self.peer is not None and self.peer_python is not None:
            check_peer(self.peer, self.peer_python)
        check_prediction(self)
        for name in (*self.tune_on, "thor3"):
            try:
                rate = registry.entry(name).rate_hz
            except InputError as err:
                raise ConfigError(f"tune_on: {err}") from None
            if abs(1 / rate - self.dt) > 0.05 * self.dt:
                raise ConfigError(f"tune_on, dt: {name} is recorded at {rate:g} Hz, not one row per dt = {self.dt:g} s")


DEFAULT_PRESET = "default"


def presets() -> dict[str, Config]:
    """default: the published client's settings and three sampling seeds; test: one seed, 4 samples, 3 folds."""
    return {
        "default": Config(),
        "test": Config(
            seeds=(0,),
            samples=4,
            folds=3,
            priors=("pretrained:corpus",),
            tune_on=("hotel",),
            sharpen_grid=(1.0, 2.0),
            beta_grid=(1.0, 2.0),
        ),
    }
