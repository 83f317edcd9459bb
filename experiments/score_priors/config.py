"""score_priors's configuration: the priors and where the real scenes lie."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config:
    """Score a prior set at n = 0 on THÖR3, eth and hotel.

    Attributes:
      priors: a run folder or pretrained:NAME; required.
      data_root: the folder holding thor/ and ewap/, e.g. ../shared/data; required.
      manifest: write the scores into the package manifest's entry of the scored pretrained:NAME and
        choose the default set again.
      progress: show progress bars.
    """

    priors: str | None = None
    data_root: str | None = None
    manifest: bool = False
    progress: bool = True


DEFAULT_PRESET = "default"


def presets() -> dict[str, Config]:
    """default and test alike: what is scored is given with --set."""
    return {"default": Config(), "test": Config()}
