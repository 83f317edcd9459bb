"""transfer_kth's configuration: the evaluation settings, the priors and the data."""

from __future__ import annotations

import dataclasses

from experiments.common import settings


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config(settings.Settings):
    """Map trained priors over the unseen library (KTH) and score them.

    The network, training settings and resolutions are the priors' own (their run's settings.json).

    Attributes:
      priors: a train_atc run folder or pretrained:NAME; none: runs/train_atc when it holds
        trained priors (the demo's first step), else the manifest's default set.
      data_dir: a folder in the published BFF layout (ATC/, KTH_track/); none: the embedded simulated scenes.
    """

    priors: str | None = None
    data_dir: str | None = None


DEFAULT_PRESET = "cpu"
HIDDEN = settings.TRAINING_FIELDS


def presets() -> dict[str, Config]:
    return settings.presets(Config)
