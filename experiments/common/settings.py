"""The settings the paper's experiments share, and their presets: the paper's, a CPU-sized one, a quick
one and a tiny test one, validated however they are built."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Literal, TypeVar, cast, get_args

from bff_jax.defaults import DEFAULT_MIN_SPEED, MAX_ALPHA, MISSING_POLICIES, Missing
from bff_jax.errors import ConfigError
from bff_jax.likelihood import FITTED_ALPHAS, Alpha
from bff_jax.prior.nets import NetConfig, tiny_config
from bff_jax.prior.train import TrainConfig

PRESETS = ("paper", "cpu", "quick", "test")
Preset = Literal["paper", "cpu", "quick", "test"]
FitOn = Literal["test", "train"]
FIT_ON: tuple[str, ...] = get_args(FitOn)
# The Settings fields that only matter when an experiment trains networks (hidden where none is trained).
TRAINING_FIELDS = frozenset({"resolutions", "fit_on", "data_parallel", "min_cell_count"}) | frozenset(
    [f"net.{f.name}" for f in dataclasses.fields(NetConfig) if f.name != "conv"]
    + [f"train.{f.name}" for f in dataclasses.fields(TrainConfig)]
)

MIN_GRID_RESOLUTION, MAX_GRID_RESOLUTION = 0.01, 100.0  # metres: a floor-field cell, a person to a hall


@dataclasses.dataclass(frozen=True, kw_only=True)
class Settings:
    """Everything an experiment run depends on.

    Attributes:
      preset: the preset the rest started from.
      net: network settings.
      train: optimisation settings.
      resolutions: network input resolutions in m/px, one prior each.
      alpha: Dirichlet concentration (>= 0), "fit" for empirical Bayes at every n, or
        "fit-people" for empirical Bayes on effective counts (each person once per cell).
      chunk: observations per curve step.
      max_n: the largest n of the curves (the whole dataset is added as the
        last point when it is smaller).
      fit_on: build the ATC models from the "test" day's first n observations
        (the paper's text) or the "train" day's (the published scripts).
      missing: metric policy for observations without a model.
      fig4_n: n of the BFF and FF panels of Fig. 4.
      grid_resolution: floor-field cell size in metres.
      data_parallel: split each training batch over all devices (batch sizes
        must divide over them).
      min_speed: track rows slower than this (m/s) are people standing, left
        out of every floor field and counted (0 keeps all rows).
      min_cell_count: cells with fewer observations than this are left out
        of training and validation (their floor field is a noisy target).
      progress: show progress bars.
    """

    preset: Preset
    net: NetConfig
    train: TrainConfig
    resolutions: tuple[float, ...] = (0.4, 0.8, 1.0)
    alpha: Alpha = 5.0
    chunk: int = 2000
    max_n: int = 140_000
    fit_on: FitOn = "test"
    missing: Missing = "uniform"
    fig4_n: int = 10_000
    grid_resolution: float = 1.0
    data_parallel: bool = False
    min_speed: float = DEFAULT_MIN_SPEED
    min_cell_count: int = 1
    progress: bool = True

    def __post_init__(self):
        _check(self)

    def to_dict(self) -> dict:
        """The settings as recorded with results (progress bars are not a setting of the results)."""
        d = dataclasses.asdict(self)
        d.pop("progress")
        d["net"] = self.net.to_dict()
        return json.loads(json.dumps(d))  # tuples as lists, as the record reads back


def _check(settings: Settings) -> None:
    """ConfigError naming the first field whose value no experiment can use."""
    try:
        object.__setattr__(settings, "resolutions", tuple(float(r) for r in settings.resolutions))
    except (TypeError, ValueError):
        raise ConfigError(f"resolutions: expected numbers in m/px, got {settings.resolutions!r}") from None
    if settings.preset not in PRESETS:
        raise ConfigError(f"preset: must be one of {', '.join(PRESETS)}, got {settings.preset!r}")
    if not isinstance(settings.net, NetConfig) or not isinstance(settings.train, TrainConfig):
        raise ConfigError("Settings: net must be a NetConfig and train a TrainConfig")
    if settings.net.k < 2:
        raise ConfigError(f"net.k: a map of dynamics needs 2 or more direction bins, got {settings.net.k}")
    if settings.train.augment and settings.net.k % 4:
        raise ConfigError(f"net.k: augmentation's quarter turns need k divisible by 4, got {settings.net.k}")
    if not settings.resolutions or not all(math.isfinite(r) and r > 0 for r in settings.resolutions):
        raise ConfigError(f"resolutions: need at least one positive resolution in m/px, got {settings.resolutions}")
    if len(set(settings.resolutions)) != len(settings.resolutions):
        raise ConfigError(f"resolutions: each may appear once, got {settings.resolutions}")
    a = settings.alpha
    if a not in FITTED_ALPHAS and not (isinstance(a, (int, float)) and _is_number(a) and 0 <= a <= MAX_ALPHA):
        raise ConfigError(
            f"alpha: must be a number from 0 to {MAX_ALPHA:g}, 'fit' or 'fit-people', got {settings.alpha!r:.40}"
        )
    if not (_is_number(settings.min_speed) and math.isfinite(settings.min_speed) and settings.min_speed >= 0):
        raise ConfigError(f"min_speed: must be a number of m/s >= 0 (0 keeps every row), got {settings.min_speed!r}")
    for name in ("chunk", "max_n", "fig4_n", "min_cell_count"):
        value = getattr(settings, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < (0 if name == "max_n" else 1):
            raise ConfigError(f"{name}: must be an integer >= {0 if name == 'max_n' else 1}, got {value!r}")
    if settings.fit_on not in FIT_ON:
        raise ConfigError(f"fit_on: must be one of {', '.join(FIT_ON)}, got {settings.fit_on!r}")
    if settings.missing not in MISSING_POLICIES:
        raise ConfigError(f"missing: must be one of {', '.join(MISSING_POLICIES)}, got {settings.missing!r}")
    if not (
        _is_number(settings.grid_resolution)
        and math.isfinite(settings.grid_resolution)
        and MIN_GRID_RESOLUTION <= settings.grid_resolution <= MAX_GRID_RESOLUTION
    ):
        raise ConfigError(
            f"grid_resolution: a cell size from {MIN_GRID_RESOLUTION:g} to {MAX_GRID_RESOLUTION:g} m, "
            f"got {settings.grid_resolution!r}"
        )
    if not isinstance(settings.data_parallel, bool):
        raise ConfigError(f"data_parallel: must be true or false, got {settings.data_parallel!r}")


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


S = TypeVar("S", bound=Settings)


def preset(name: str, cls: type[S] = Settings, **fields) -> S:  # type: ignore[assignment]
    """The settings of a preset as `cls` (an experiment's Config), with `fields` set on top.

    paper: the paper's network and training; cpu: a compact network, 30
    epochs, about 25 minutes for the mall on 2 cores; quick: the tiny network,
    2 epochs, shorter curves; test: the tiny network, 1 epoch, for the test suite.
    """
    if name == "paper":
        values: dict = {"net": NetConfig(), "train": TrainConfig()}
    elif name == "cpu":
        # About 0.3 s per step at batch 32 on 2 cores: 3 x 30 epochs of the mall's ~1,450 cells in 25 minutes.
        net = NetConfig(
            window=32, first_filters=16, growth=8, down_layers=(2,) * 4, bottleneck_layers=2, up_layers=(2,) * 4
        )
        values = {"net": net, "train": TrainConfig(epochs=30)}
    elif name == "quick":
        values = {"net": tiny_config(), "train": TrainConfig(epochs=2, eval_batch=64), "max_n": 20_000, "fig4_n": 2000}
    elif name == "test":
        train = TrainConfig(epochs=1, batch_size=8, eval_batch=64)
        values = {"net": tiny_config(), "train": train, "max_n": 100_000, "chunk": 1000, "fig4_n": 500}
    else:
        raise ConfigError(f"unknown preset {name!r}; choose from {', '.join(PRESETS)}")
    return cls(preset=cast(Preset, name), **(values | fields))


def presets(cls: type[S] = Settings, names=PRESETS, **fields) -> dict[str, S]:  # type: ignore[assignment]
    """name -> `preset(name, cls, **fields)` for each of `names`."""
    return {name: preset(name, cls, **fields) for name in names}
