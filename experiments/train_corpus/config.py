"""train_corpus's configuration: the shared settings, the corpus, the ATC hours and the sampler."""

from __future__ import annotations

import dataclasses
from typing import Literal

from bff_jax.errors import ConfigError
from experiments.common import settings
from experiments.common.cli import AUTO


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config(settings.Settings):
    """Train priors on the corpus' training buildings (and the real ATC training hours if given).

    Attributes:
      corpus: a corpus folder; none: the shipped one.
      atc: the real ATC folder (hourly layout), whose hours 9-14 are added; none: the corpus alone.
      balance: the sampler's power, 0..1: 0 samples every pair alike, 1 every building alike.
      cell_weight: also weigh cells by their observations (none, sqrt, log).
    """

    corpus: str | None = None
    atc: str | None = None
    balance: float = 0.5
    cell_weight: Literal["none", "sqrt", "log"] = "none"

    def __post_init__(self):
        super().__post_init__()
        if not 0.0 <= self.balance <= 1.0:
            raise ConfigError(f"balance: must lie in [0, 1], got {self.balance}")


DEFAULT_PRESET = AUTO
HIDDEN = ("fit_on", "alpha", "chunk", "max_n", "missing", "fig4_n")


def presets() -> dict[str, Config]:
    return settings.presets(Config)
