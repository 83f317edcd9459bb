"""realism's configuration: the corpus and the real scenes beside it."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config:
    """How real is the corpus: upper bound and people the floor field needs, beside real scenes.

    Attributes:
      corpus: a corpus folder; none: the shipped one.
      data_dir: the folder with atc-20121024/, thor/, ewap/ (any of them), e.g. ../shared/data;
        none: the corpus alone.
    """

    corpus: str | None = None
    data_dir: str | None = None


DEFAULT_PRESET = "default"


def presets() -> dict[str, Config]:
    """default and test alike: the work is reading metadata and a few real scenes."""
    return {"default": Config(), "test": Config()}
