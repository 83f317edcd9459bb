"""real_atc's configuration: the shared settings, the hour split, the extra prior rows and the data."""

from __future__ import annotations

import dataclasses

from experiments.common import settings
from experiments.common.cli import AUTO


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config(settings.Settings):
    """Train priors on some hours of the real ATC day, score them on other hours.

    Attributes:
      data_dir: the hourly ATC folder (localization_grid.yaml, hourly/atc-<mmdd>-<h>_<train|test>.csv),
        e.g. ../shared/data/atc-20121024; required.
      train_hours: hours whose _train files train the priors and _test files validate them ("9-14", "9,11").
      test_hours: hours whose files (train and test) build and score the curves; disjoint from train_hours.
      priors: trained networks to score instead of training (a run folder or pretrained:NAME; the shipped
        pretrained:atc-real is this experiment's cpu run); none: train them.
      sim_priors: priors trained elsewhere for extra Table I rows: a run folder, pretrained:NAME, or none.
      cliff: CLiFF-maps of the mall (mod_ros XML or CLiFF-LHMP CSV), each a Table I row beside FF and BFF,
        e.g. ../shared/data/cliff/atc-20121024-cliff.csv (comma-separated).
    """

    data_dir: str | None = None
    train_hours: str = "9-14"
    test_hours: str = "15-20"
    priors: str | None = None
    sim_priors: str | None = "pretrained:sim-mall"
    cliff: tuple[str, ...] = ()


DEFAULT_PRESET = AUTO
HIDDEN = ("fit_on",)
# Cells with fewer training observations are noisy targets; leaving them out gave +5 points at n = 0 (README).
MIN_CELL_COUNT = 10


def presets() -> dict[str, Config]:
    return settings.presets(Config, min_cell_count=MIN_CELL_COUNT)
