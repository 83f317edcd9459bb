"""The CLiFF-map side numbers of real_atc's README, measured: the reference point the CLiFF-map's own code
gives, the mod_ros XML's west part against the CSV and the atc-real prior (L, and the log score and Brier
loss on the people of the _test files), and a THÖR3 prior written as a CLiFF-map and read back.

The CLiFF-maps were built from the whole day (every hour, every person), so no score of theirs here is held
out; the atc-real prior never saw hours 15-20.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np

import bff_jax as bff
from bff_jax.errors import ConfigError
from bff_jax.io import atc_hourly, datasets, thor
from bff_jax.io.model_file import load_model
from bff_jax.scores import score_report
from experiments.cliff_checks.config import Config
from experiments.common.rundir import RunDir

ATC_GRID = bff.Grid((-42.0, -40.0), 1.0, (60, 122))


def run(config: Config, workdir: Path) -> dict:
    """Write `workdir`/checks.json; returns its record."""
    data = Path(config.data)
    atc_prior = load_model(config.atc_prior)
    if atc_prior.grid != ATC_GRID:
        raise ConfigError(
            f"atc_prior: {config.atc_prior} is on {atc_prior.grid.describe()}, not the ATC grid of the checks"
        )
    room = thor.load_room(data / "thor")
    thor_prior = load_model(config.thor_prior)  # read (and refused) before the long work
    room_grid = datasets.floor_field_grid(room.occupancy, room.occupancy.origin, thor_prior.grid.resolution)
    if thor_prior.grid != room_grid:
        raise ConfigError(
            f"thor_prior: {config.thor_prior} is on {thor_prior.grid.describe()}, not THÖR3's floor-field grid "
            f"({room_grid.describe()}): not a prior of the THÖR3 room"
        )
    out = reference_and_west(data, atc_prior.probabilities)
    out["round_trip_thor3"] = round_trip(room, thor_prior, config.thor_prior)
    RunDir(workdir).write_json(Path(workdir) / "checks.json", out)
    print(json.dumps(out, indent=1))
    return out


def reference_and_west(data: Path, atc_prior: np.ndarray) -> dict:
    """The shared reference point (every row of hours 15-20), and the XML's west part beside the CSV and prior."""
    cliffs = data / "cliff"
    csv = bff.read_cliff(cliffs / "atc-20121024-cliff.csv")
    xml = bff.read_cliff(cliffs / "shopping_center_20121024_1s.xml")
    every = atc_hourly.load_hours(data / "atc-20121024", range(15, 21), min_speed=0).tracks
    xya = (every.x, every.y, every.motion_angle)
    out: dict = {
        "reference_point_all_rows": {
            "observations": len(every),
            "per_observation_radius_0.75": bff.observation_likelihood(csv, *xya, radius=0.75).value,
            "per_cell": bff.likelihood_report(bff.cliff_to_grid(csv, ATC_GRID), ATC_GRID, *xya).value,
        }
    }
    moving = atc_hourly.load_hours(data / "atc-20121024", range(15, 21)).tracks
    xya = (moving.x, moving.y, moving.motion_angle)
    west = bff.cliff_to_grid(xml, ATC_GRID)
    covered = west.sum(-1, keepdims=True) > 0
    models = {"xml": west, "csv": bff.cliff_to_grid(csv, ATC_GRID), "atc-real 1 m prior": atc_prior}
    out["west_part"] = {"cells": int(covered.sum())}
    for name, m in models.items():
        r = bff.likelihood_report(np.where(covered, m, 0), ATC_GRID, *xya, missing="skip")
        out["west_part"][name] = {"L": r.value, "observations": r.n_observations - r.n_outside - r.n_no_model}
    test = atc_hourly.load_hours(data / "atc-20121024", range(15, 21), ("test",)).tracks
    out["west_part_test_files"] = {"people": int(np.unique(test.person_id).size)}
    for name, m in models.items():
        r = score_report(np.where(covered, m, 0), ATC_GRID, test.x, test.y, test.motion_angle, missing="skip")
        out["west_part_test_files"][name] = {
            "L": r.likelihood,
            "log_score": r.log_score,
            "brier": r.brier,
            "zero_probability": r.n_zero,
            "observations": r.n_observations - r.n_outside - r.n_no_model,
        }
    return out


def round_trip(room: thor.Room, prior, prior_file: str) -> dict:
    """A THÖR3 prior (a loaded model file) written as a mod_ros XML and read back onto its grid: L before and
    after."""
    xya = (room.tracks.x, room.tracks.y, room.tracks.motion_angle)
    with tempfile.TemporaryDirectory() as folder:
        path = bff.write_cliff_xml(
            bff.cliff_from_probabilities(prior.probabilities, prior.grid), Path(folder) / "m.xml", 1.0
        )
        back = bff.cliff_to_grid(bff.read_cliff(path), prior.grid, radius=prior.grid.resolution / 2)
    return {
        "prior": str(prior_file),
        "L": bff.likelihood_report(prior.probabilities, prior.grid, *xya).value,
        "L_read_back": bff.likelihood_report(back, prior.grid, *xya).value,
        "max_probability_change": float(np.abs(back - prior.probabilities).max()),
    }
