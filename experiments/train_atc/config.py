"""train_atc's configuration: the shared settings and where the data lies."""

from __future__ import annotations

import dataclasses

from experiments.common import settings
from experiments.common.cli import AUTO


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config(settings.Settings):
    """Train the priors on the mall's training day, score them on its test day.

    Attributes:
      data_dir: a folder in the published BFF layout (ATC/, KTH_track/); none: the embedded simulated scenes.
      priors: trained networks to score instead of training (a run folder or pretrained:NAME; the shipped
        pretrained:sim-mall is this experiment's cpu run); none: train them.
    """

    data_dir: str | None = None
    priors: str | None = None


DEFAULT_PRESET = AUTO


def presets() -> dict[str, Config]:
    return settings.presets(Config)
