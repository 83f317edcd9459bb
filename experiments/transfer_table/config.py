"""transfer_table's configuration: the rows (prior sets and runs) and the scenes."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config:
    """One transfer table on scenes no network saw: prior sets against uniform and the floor field.

    Attributes:
      rows: the table's rows besides uniform, each NAME=RUN[+RUN...] (one or more run folders or
        pretrained:NAME, e.g. one per seed); comma-separated.
      shared: the folder with the real scenes' folders (thor/, ewap/, atc-20121024/, grand_central/, ...; each
        optional), e.g. ../shared/data; none: the simulated library and the corpus only.
      corpus: a corpus folder whose test buildings become scenes; none: the shipped corpus.
      cell: the floor-field grid's cell size in metres.
      progress: show progress bars.
    """

    rows: tuple[str, ...] = (
        "sim-mall=pretrained:sim-mall",
        "atc-real=pretrained:atc-real",
        "corpus=pretrained:corpus",
    )
    shared: str | None = None
    corpus: str | None = None
    cell: float = 1.0
    progress: bool = True


DEFAULT_PRESET = "default"


def presets() -> dict[str, Config]:
    """default: the shipped sets on every scene found; test: the sim-mall set alone."""
    return {"default": Config(), "test": Config(rows=("sim-mall=pretrained:sim-mall",))}
