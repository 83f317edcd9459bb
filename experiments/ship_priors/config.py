"""ship_priors's configuration: which run, as which set, with which scores."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config:
    """Ship a run's networks as one of the package's prior sets.

    Attributes:
      run: the run folder to ship (settings.json and priors/<resolution>/); required.
      name: the set's name (pretrained:NAME); an existing set is replaced.
      scores: the set's transfer_scores.json (score_priors); none: the run's own, if it has one.
      description: one line on what the set is; none: the replaced set's.
      root: the folder of the sets and their manifest.json; none: the installed package's (bff_jax/pretrained).
      default: make the set the manifest's fixed default (kept whatever scores other sets get later), at its
        largest resolution.
      leave_one_out: a transfer_real table.json to record with the set: the leave-one-building-out table
        and the compute it took; none: nothing.
    """

    run: str | None = None
    name: str = "sim-mall"
    scores: str | None = None
    description: str | None = None
    root: str | None = None
    default: bool = False
    leave_one_out: str | None = None


DEFAULT_PRESET = "default"


def presets() -> dict[str, Config]:
    """default and test alike: the run is given with --set run=DIR."""
    return {"default": Config(), "test": Config()}
