"""transfer_real's configuration: the shared settings, the real scenes, the folds and the training variant."""

from __future__ import annotations

import dataclasses
from typing import Literal

from bff_jax.errors import ConfigError
from bff_jax.io.registry import REAL_NAMES
from experiments.common import settings
from experiments.common.cli import AUTO

ALL = "all"  # the fold that leaves no scene out: the network to ship


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config(settings.Settings):
    """Leave one real building out: train on the other real scenes, score the one left out.

    Attributes:
      shared: the folder with the real scenes' folders (../shared/data); every scene of `scenes` must be there.
      scenes: the real scenes (registry names) that train and are scored, each made comparable (1 Hz, one
        standing rule).
      folds: the scenes left out in turn (each of `scenes`), and "all" for the network trained on every one;
        none (`--set folds=`) trains nothing and rebuilds the table from the folds scored so far.
      start: the network each fold starts from: none (the seed's initialisation) or a run folder or
        pretrained:NAME of the same network, fine-tuned (e.g. pretrained:corpus, trained on the corpus alone),
        or of one with fewer map layers (`net.inputs`) or no concentration head (`net.concentration_head`),
        widened to this one (`bff_jax.prior.nets.widen`); one trained on a scene that a fold leaves out is refused.
      corpus: also train on a corpus's training buildings (simulated, 1 Hz, unknown space occupied): a corpus
        folder, "shipped" for the package's, or none.
      balance: the sampler's power, 0..1: 0 samples every pair alike, 1 every scene alike.
      cell_weight: also weigh cells by their observations (none, sqrt, log).
      temper: calibrate each prior by weights fitted on the other folds (the table shows it beside the raw
        one): mixed with uniform, and with `companion` where one is named.
      calibrate_by: what those weights maximise over the other folds' n = 0 held-out log scores: their mean,
        or their lowest ("worst": a guard for the building the prior knows least, at a cost to the rest).
      companion: a network blended into each fold's prior by a share fitted on the other folds (pretrained:NAME
        or a run folder, at the resolution of its lowest validation loss; e.g. pretrained:corpus); one
        trained on a scene that a fold leaves out is refused; none: uniform alone.
      people: the largest number of pool people of the held-out curves (0: all of them).
      baselines: prior sets scored beside, at n = 0 (pretrained:NAME or run folders; at the resolution of
        their lowest validation loss).
    """

    shared: str | None = None
    scenes: tuple[str, ...] = REAL_NAMES
    folds: tuple[str, ...] = (*REAL_NAMES, ALL)
    start: str | None = None
    corpus: str | None = None
    balance: float = 0.5
    cell_weight: Literal["none", "sqrt", "log"] = "sqrt"
    temper: bool = True
    calibrate_by: Literal["mean", "worst"] = "mean"
    companion: str | None = None
    people: int = 0
    baselines: tuple[str, ...] = ("pretrained:corpus",)

    def __post_init__(self):
        super().__post_init__()
        if not 0.0 <= self.balance <= 1.0:
            raise ConfigError(f"balance: must lie in [0, 1], got {self.balance}")
        unknown = [s for s in self.scenes if s not in REAL_NAMES]
        if unknown or len(set(self.scenes)) != len(self.scenes) or len(self.scenes) < 2:
            raise ConfigError(
                f"scenes: two or more distinct real scenes of {', '.join(REAL_NAMES)}; got {', '.join(self.scenes)}"
            )
        bad = [f for f in self.folds if f != ALL and f not in self.scenes]
        if bad or len(set(self.folds)) != len(self.folds):
            raise ConfigError(f"folds: distinct names among scenes and {ALL!r}; got {', '.join(self.folds)}")
        if isinstance(self.people, bool) or not isinstance(self.people, int) or self.people < 0:
            raise ConfigError(f"people: must be an integer >= 0, got {self.people!r}")


DEFAULT_PRESET = AUTO
HIDDEN = ("fit_on", "alpha", "chunk", "max_n", "missing", "fig4_n", "grid_resolution", "min_speed")


def presets() -> dict[str, Config]:
    """The shared presets at one input resolution (0.8 m/px, the shipped general set's), 12 epochs for cpu."""
    out = {}
    for name, config in settings.presets(Config).items():
        train = dataclasses.replace(config.train, epochs=12) if name == "cpu" else config.train
        out[name] = dataclasses.replace(config, resolutions=(0.8,), train=train)
    return out
