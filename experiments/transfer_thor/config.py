"""transfer_thor's configuration: the evaluation settings, the priors, the room and its CLiFF-maps."""

from __future__ import annotations

import dataclasses

from experiments.common import settings

# The room holds about 2,600 moving observations: the curves step by 100.
CHUNK = 100


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config(settings.Settings):
    """Map priors over a real lab room no network saw (THÖR3) and score them.

    The network and resolutions are the priors' own.

    Attributes:
      data_dir: the THÖR folder (one map YAML and headerless CSV runs), e.g. ../shared/data/thor; required.
      priors: a run folder or pretrained:NAME; none: the manifest's default set.
      cliff: CLiFF-maps of the room (XML or CSV), each a Table I row, e.g.
        ../shared/data/cliff/thor3_cliff.csv (comma-separated).
    """

    data_dir: str | None = None
    priors: str | None = None
    cliff: tuple[str, ...] = ()


DEFAULT_PRESET = "cpu"
HIDDEN = settings.TRAINING_FIELDS


def presets() -> dict[str, Config]:
    return settings.presets(Config, chunk=CHUNK)
