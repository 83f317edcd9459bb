"""effective_alpha's configuration: where the real scenes lie."""

from __future__ import annotations

import dataclasses

from experiments.common import settings


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config(settings.Settings):
    """Alpha fitted on raw counts against alpha fitted on effective counts, held out, on every scene there is.

    Attributes:
      shared: the folder with atc-20121024/, thor/ and ewap/ (each optional), e.g. ../shared/data;
        none: the simulated scenes only.
    """

    shared: str | None = None


DEFAULT_PRESET = "cpu"
HIDDEN = settings.TRAINING_FIELDS | {"alpha", "chunk", "max_n", "missing", "fig4_n"}


def presets() -> dict[str, Config]:
    return settings.presets(Config)
