"""cliff_checks's configuration: the shared data and the two priors the checks compare."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config:
    """The CLiFF-map checks: a reference point, the mod_ros XML's west part and a THÖR3 round trip.

    Attributes:
      data: the folder with cliff/, atc-20121024/ and thor/, e.g. ../shared/data.
      atc_prior: the ATC prior model file that `real_atc` writes (prior_atc_1.npz).
      thor_prior: the THÖR3 prior model file that `transfer_thor` writes (prior_thor3_0.8.npz).
    """

    data: str = "../shared/data"
    atc_prior: str = "runs/real_atc_cliff/prior_atc_1.npz"
    thor_prior: str = "runs/transfer_thor_cliff/prior_thor3_0.8.npz"


DEFAULT_PRESET = "default"


def presets() -> dict[str, Config]:
    """default and test alike: the inputs are given with --set."""
    return {"default": Config(), "test": Config()}
