"""train_corpus's configuration: the shared settings, the corpus, the ATC hours and the sampler."""

from __future__ import annotations

import dataclasses
from typing import Literal

from bff_jax.errors import ConfigError
from bff_jax.io.registry import REAL_NAMES
from experiments.common import settings
from experiments.common.cli import AUTO


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config(settings.Settings):
    """Train priors on the corpus' training buildings (and real scenes if given).

    Attributes:
      corpus: a corpus folder; none: the shipped one.
      atc: the real ATC folder (hourly layout), whose hours 9-14 are added; none: the corpus alone.
      scenes: real scenes of the registry (e.g. thor3,eth) added with all their people, each made
        comparable (1 Hz, one standing rule, unknown space as the registry says); they need `shared`,
        and exclude `atc`.
      shared: the folder with the real scenes' folders (../shared/data).
      balance: the sampler's power, 0..1: 0 samples every pair alike, 1 every building alike.
      cell_weight: also weigh cells by their observations (none, sqrt, log).
    """

    corpus: str | None = None
    atc: str | None = None
    scenes: tuple[str, ...] = ()
    shared: str | None = None
    balance: float = 0.5
    cell_weight: Literal["none", "sqrt", "log"] = "none"

    def __post_init__(self):
        super().__post_init__()
        if not 0.0 <= self.balance <= 1.0:
            raise ConfigError(f"balance: must lie in [0, 1], got {self.balance}")
        bad = [s for s in self.scenes if s not in REAL_NAMES]
        if bad or len(set(self.scenes)) != len(self.scenes):
            raise ConfigError(f"scenes: distinct real scenes of {', '.join(REAL_NAMES)}; got {', '.join(self.scenes)}")
        if self.scenes and self.shared is None:
            raise ConfigError(
                "shared: the folder with the real scenes is needed for scenes (e.g. --set shared=../shared/data)"
            )
        if self.scenes and self.atc is not None:
            raise ConfigError("atc and scenes: give one (scenes=atc adds the whole comparable ATC day)")


DEFAULT_PRESET = AUTO
HIDDEN = ("fit_on", "alpha", "chunk", "max_n", "missing", "fig4_n")


def presets() -> dict[str, Config]:
    return settings.presets(Config)
