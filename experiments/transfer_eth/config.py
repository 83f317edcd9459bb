"""transfer_eth's configuration: the shared settings, which scene trains and which tests, the mall priors."""

from __future__ import annotations

import dataclasses
from typing import Literal

from bff_jax.errors import ConfigError
from experiments.common import scenes, settings
from experiments.common.cli import AUTO

Scene = Literal["eth", "hotel"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config(settings.Settings):
    """Train a prior on one ETH scene, score it on the other, and the mall priors on both.

    Attributes:
      data_dir: the EWAP folder (seq_eth/, seq_hotel/), e.g. ../shared/data/ewap; required.
      train_scene: the scene the prior is trained on.
      test_scene: the scene it is scored on.
      priors: a run folder or pretrained:NAME with mall priors; none: the manifest's default set.
    """

    data_dir: str | None = None
    train_scene: Scene = "hotel"
    test_scene: Scene = "eth"
    priors: str | None = None

    def __post_init__(self):
        super().__post_init__()
        if self.train_scene == self.test_scene:
            raise ConfigError(
                f"train_scene, test_scene: both {self.train_scene!r}: scoring on the scene trained on is no transfer"
            )


DEFAULT_PRESET = AUTO
HIDDEN = ("fit_on",)


def presets() -> dict[str, Config]:
    return settings.presets(Config, chunk=scenes.EWAP_CHUNK)
