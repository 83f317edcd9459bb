"""alpha_study's configuration: the evaluation settings, the priors, the simulated and the ETH scenes."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from experiments.common import settings

# The ETH scenes where the project keeps them, when they are there.
SHARED_EWAP = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "ewap"


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config(settings.Settings):
    """Fixed alpha against alpha fitted by empirical Bayes, on the simulated mall and library and the ETH scenes.

    Attributes:
      priors: a train_atc run folder or pretrained:NAME; none: runs/train_atc when it holds trained
        priors, else the manifest's default set.
      data_dir: a folder in the published BFF layout; none: the embedded simulated scenes.
      ewap_dir: the ETH scenes (seq_eth/, seq_hotel/); none leaves them out.
    """

    priors: str | None = None
    data_dir: str | None = None
    ewap_dir: str | None = str(SHARED_EWAP) if SHARED_EWAP.is_dir() else None


DEFAULT_PRESET = "cpu"
HIDDEN = settings.TRAINING_FIELDS | {"alpha"}


def presets() -> dict[str, Config]:
    return settings.presets(Config)
