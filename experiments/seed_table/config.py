"""seed_table's configuration: the runs to summarise."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config:
    """Table I over runs of one experiment that differ only in their seed.

    Attributes:
      runs: run folders with a table1.json each (comma-separated; at least two).
    """

    runs: tuple[str, ...] = ()


DEFAULT_PRESET = "default"


def presets() -> dict[str, Config]:
    """default and test alike: the runs are given with --set runs=A,B,C."""
    return {"default": Config(), "test": Config()}
