"""make_corpus's configuration: how many buildings, their seed and how many people."""

from __future__ import annotations

import dataclasses

from bff_jax.errors import ConfigError


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config:
    """A corpus of procedural buildings with JuPedSim crowds (the shipped one: the default preset).

    Attributes:
      n: number of buildings (at least 3: training, validation and test buildings).
      seed: the buildings and crowds all derive from it.
      people_scale: fraction of each building's demand (small test corpora).
      progress: show progress bars.
    """

    n: int = 40
    seed: int = 0
    people_scale: float = 1.0
    progress: bool = True

    def __post_init__(self):
        if self.n < 3:
            raise ConfigError(f"n: at least 3 buildings (one each to train, validate and test on), got {self.n}")
        if self.seed < 0:
            raise ConfigError(f"seed: a whole number >= 0, got {self.seed}")
        if not 0 < self.people_scale <= 1:
            raise ConfigError(f"people_scale: must lie in (0, 1], got {self.people_scale}")


DEFAULT_PRESET = "default"


def presets() -> dict[str, Config]:
    """default: the shipped corpus (40 buildings); test: 3 small ones, for the test suite."""
    return {"default": Config(), "test": Config(n=3, people_scale=0.05)}
