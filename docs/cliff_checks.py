"""The README's CLiFF-map side numbers, measured: the shared reference point, the XML's west part, a round trip.

python docs/cliff_checks.py [--data ../shared/data] [--atc-prior runs/real_atc_cliff/prior_atc_1.npz]
       [--thor-prior runs/transfer_thor_cliff/prior_thor3_0.8.npz] [--out docs/results/cliff/checks.json]

The priors are those `experiments.real_atc` and `experiments.transfer_thor`
write (README, "Side by side on the real ATC mall and THÖR3").
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

import bff_jax as bff
from bff_jax.io import atc_hourly, thor
from bff_jax.io.model_file import load_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="../shared/data", type=Path)
    parser.add_argument("--atc-prior", default="runs/real_atc_cliff/prior_atc_1.npz")
    parser.add_argument("--thor-prior", default="runs/transfer_thor_cliff/prior_thor3_0.8.npz")
    parser.add_argument("--out", default="docs/results/cliff/checks.json", type=Path)
    args = parser.parse_args()
    cliffs = args.data / "cliff"
    csv, xml = (
        bff.read_cliff(cliffs / "atc-20121024-cliff.csv"),
        bff.read_cliff(cliffs / "shopping_center_20121024_1s.xml"),
    )
    grid = bff.Grid((-42.0, -40.0), 1.0, (60, 122))
    every = atc_hourly.load_hours(args.data / "atc-20121024", range(15, 21), min_speed=0).tracks
    xya = (every.x, every.y, every.motion_angle)
    out: dict = {
        "reference_point_all_rows": {
            "observations": len(every),
            "per_observation_radius_0.75": bff.observation_likelihood(csv, *xya, radius=0.75).value,
            "per_cell": bff.likelihood_report(bff.cliff_to_grid(csv, grid), grid, *xya).value,
        }
    }
    moving = atc_hourly.load_hours(args.data / "atc-20121024", range(15, 21)).tracks
    xya = (moving.x, moving.y, moving.motion_angle)
    west = bff.cliff_to_grid(xml, grid)
    covered = west.sum(-1, keepdims=True) > 0
    models = {
        "xml": west,
        "csv": bff.cliff_to_grid(csv, grid),
        "atc-real 1 m prior": load_model(args.atc_prior).probabilities,
    }
    out["west_part"] = {"cells": int(covered.sum())} | {
        name: {
            "L": (r := bff.likelihood_report(np.where(covered, m, 0), grid, *xya, missing="skip")).value,
            "observations": r.n_observations - r.n_outside - r.n_no_model,
        }
        for name, m in models.items()
    }
    room = thor.load_room(args.data / "thor")
    prior = load_model(args.thor_prior)
    xya = (room.tracks.x, room.tracks.y, room.tracks.motion_angle)
    with tempfile.TemporaryDirectory() as folder:
        path = bff.write_cliff_xml(
            bff.cliff_from_probabilities(prior.probabilities, prior.grid), Path(folder) / "m.xml", 1.0
        )
        back = bff.cliff_to_grid(bff.read_cliff(path), prior.grid, radius=prior.grid.resolution / 2)
    out["round_trip_thor3"] = {
        "prior": str(args.thor_prior),
        "L": bff.likelihood_report(prior.probabilities, prior.grid, *xya).value,
        "L_read_back": bff.likelihood_report(back, prior.grid, *xya).value,
        "max_probability_change": float(np.abs(back - prior.probabilities).max()),
    }
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
