"""seed_table's configuration: the runs to summarise."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config:
    """Table I, or transfer_real's leave-one-out table, over runs of one experiment that differ only in their seed.

    Attributes:
      runs: run folders with a table1.json each, or transfer_real work folders with a table.json each
        (comma-separated; at least two).
      ignore: settings (dotted names, e.g. start,companion) allowed to differ too, for runs that name the same
        network by two names; the summary lists them.
    """

    runs: tuple[str, ...] = ()
    ignore: tuple[str, ...] = ()


DEFAULT_PRESET = "default"


def presets() -> dict[str, Config]:
    """default and test alike: the runs are given with --set runs=A,B,C."""
    return {"default": Config(), "test": Config()}
