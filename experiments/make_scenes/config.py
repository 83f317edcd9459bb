"""make_scenes's configuration: where the scenes go, their seed and how long they are simulated."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config:
    """The embedded simulated mall and library (the shipped ones: the default preset).

    Attributes:
      data_dir: where the scenes are written in the BFF layout; none: the package's embedded data
        (regenerating them in place).
      seed: the scenes all derive from it.
      scale: fraction of the default simulated durations.
      progress: show progress bars.
    """

    data_dir: str | None = None
    seed: int = 0
    scale: float = 1.0
    progress: bool = True


DEFAULT_PRESET = "default"


def presets() -> dict[str, Config]:
    """default: the embedded scenes; test: 2 % of their duration, for the test suite (give data_dir)."""
    return {"default": Config(), "test": Config(scale=0.02)}
