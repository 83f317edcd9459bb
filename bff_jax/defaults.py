"""Defaults and choices shared by the library and the `bff` command, in a module that imports nothing heavy.

The command line builds its `--help` from these without loading JAX; the
modules that use them import them from here.
"""

from __future__ import annotations

import math
from typing import Literal, get_args

DEFAULT_ALPHA = 5.0  # the paper's concentration
# Beyond this a concentration overflows float32 arithmetic (alpha * prior + counts, N + alpha).
MAX_ALPHA = 1e30

# Slower than this a person stands: the motion angle of the row carries no direction (THOR writes 0 there).
DEFAULT_MIN_SPEED = 0.1
TrackFormat = Literal["curated", "headerless", "atc-raw"]
TRACK_FORMATS: tuple[str, ...] = get_args(TrackFormat)
LengthUnit = Literal["m", "mm", "cm"]
LENGTH_UNITS: dict[str, float] = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}
AngleUnit = Literal["rad", "deg"]
ANGLE_UNITS: tuple[str, ...] = get_args(AngleUnit)

# What an observation off the grid or in a cell without a model scores.
Missing = Literal["uniform", "skip", "zero"]
MISSING_POLICIES: tuple[str, ...] = get_args(Missing)

# Which cells `bff prior` runs the network on.
Cells = Literal["all", "free"]
CELLS: tuple[str, ...] = get_args(Cells)

DEFAULT_ANGLE_SIGMA = math.pi / 16  # the written components' angle spread: about 95 % of a bin's mass stays in it
DEFAULT_SPEED = 1.0  # m/s, written where a map has no speeds
DEFAULT_SPEED_SIGMA = 0.3  # m/s, the spread of walking speeds written with them
RADIUS_OF_SPACING = 0.75  # default radius: this fraction of the spacing of the map's locations

HOUR_S = 3_600.0
DAY_S = 86_400.0
# Held-out curves (bff_jax.heldout, bff curve): how people split, and the alpha rules that fit alpha.
SPLITS = ("alternate", "random", "time")
ALPHA_RULES = ("eb", "eb-flat", "eb-people", "heldout")
MAX_SPEED = 1e3  # m/s: faster is no walker (a unit or a column mistaken)
