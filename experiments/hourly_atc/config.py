"""hourly_atc's configuration: the hours, the learned prior and the local time of the ATC files."""

from __future__ import annotations

import dataclasses

from bff_jax.defaults import DEFAULT_MIN_SPEED
from bff_jax.errors import ConfigError


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config:
    """An all-day map from the morning hours, and per afternoon hour the all-day BFF, hourly FF and hourly BFF.

    Attributes:
      data_dir: the hourly ATC folder, e.g. ../shared/data/atc-20121024; required.
      min_speed: track rows slower than this (m/s) are people standing, left out and counted.
      all_day_hours: hours whose files (train and test) build the all-day map ("9-14").
      hours: hours modelled one by one, from their _train files, scored on their _test files ("15-20").
      priors: the learned prior's run folder or pretrained:NAME.
      resolution: its input resolution in m/px (1: atc-real's best on ATC).
      utc_offset: hours from the files' UTC times to local time (ATC is in Japan: 9).
      progress: show progress bars.
    """

    data_dir: str | None = None
    min_speed: float = DEFAULT_MIN_SPEED
    all_day_hours: str = "9-14"
    hours: str = "15-20"
    priors: str = "pretrained:atc-real"
    resolution: float = 1.0
    utc_offset: float = 9.0
    progress: bool = True

    def __post_init__(self):
        if not -24 < self.utc_offset < 24:
            raise ConfigError(f"utc_offset: expected hours between -24 and 24, got {self.utc_offset!r}")
        if not self.resolution > 0 or not self.min_speed >= 0:
            raise ConfigError("resolution must be positive and min_speed at least 0")


DEFAULT_PRESET = "default"


def presets() -> dict[str, Config]:
    """default: the README's run; test: two afternoon hours, for the test suite."""
    return {"default": Config(), "test": Config(hours="15-16")}
