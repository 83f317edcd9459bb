"""Writing the simulated scenes in the published BFF data layout."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from bff_jax._files import atomic_path
from bff_jax.floor_field import transition_counts
from bff_jax.io import datasets
from bff_jax.io.maps import write_ros_map
from bff_jax.io.tracks import Tracks, write_curated_csv
from bff_jax.scenes.crowd import Demand, SimulationReport, simulate
from bff_jax.scenes.plans import FloorPlan, library_plan, mall_plan, rasterize

MALL_DAYS = {
    datasets.ATC_TRAIN_DAY: Demand(
        duration_s=600,
        entrance_rates={"west": 0.30, "east": 0.25, "north": 0.15, "south": 0.20},
        shop_rate=0.30,
        exit_weights={"west": 1.0, "east": 1.2, "north": 0.6, "south": 0.8},
        shop_weight=2.0,
        browse_probability=0.4,
    ),
    datasets.ATC_TEST_DAY: Demand(
        duration_s=650,
        entrance_rates={"west": 0.22, "east": 0.30, "north": 0.25, "south": 0.12},
        shop_rate=0.40,
        exit_weights={"west": 1.1, "east": 0.8, "north": 1.0, "south": 0.5},
        shop_weight=2.5,
        browse_probability=0.5,
        browse_weights={"kiosk-a": 3.0, "kiosk-b": 3.0, "planter": 2.0},
    ),
}
LIBRARY_DAY = Demand(
    duration_s=1200,
    entrance_rates={"west": 0.25, "east": 0.20, "stairs": 0.15},
    shop_rate=0.10,
    exit_weights={"west": 1.0, "east": 0.9, "stairs": 0.7},
    shop_weight=0.8,
    browse_probability=0.55,
    max_browse=3,
    browse_weights={"desk": 2.0, "catalogue": 1.5},
)
SEEDS = {"mall": 1, "library": 3}


@dataclasses.dataclass(frozen=True)
class Scene:
    plan: FloorPlan
    tracks: Tracks
    report: SimulationReport


def scaled(demand: Demand, scale: float) -> Demand:
    """The same demand over `scale` times the duration (for small test scenes)."""
    return dataclasses.replace(demand, duration_s=demand.duration_s * scale)


def write_scenes(out_dir: str | Path, seed: int = 0, scale: float = 1.0, progress: bool = True) -> dict:
    """Simulate the mall (two days) and the library and write them in the BFF layout.

    Args:
      out_dir: the data folder (ATC/ and KTH_track/ are created in it).
      seed: added to each scene's seed; the same seed gives the same files.
      scale: fraction of the default durations (1.0 for the shipped scenes).

    Returns:
      The metadata also written to out_dir/scenes.json.
    """
    out = Path(out_dir)
    mall, library = mall_plan(), library_plan()
    info: dict[str, Any] = {"seed": seed, "scale": scale, "simulator": _jupedsim_version(), "environments": {}}
    mall_map = rasterize(mall)
    write_ros_map(mall_map, out / "ATC" / "localization_grid.yaml")
    days = {}
    for i, (day, demand) in enumerate(MALL_DAYS.items()):
        tracks, report = simulate(mall, scaled(demand, scale), seed=SEEDS["mall"] + 10 * i + seed, progress=progress)
        write_curated_csv(tracks, out / "ATC" / "subsampled" / f"atc-{day}_5.csv.gz", length_unit="mm")
        days[day] = Scene(mall, tracks, report)
    library_map = rasterize(library)
    write_ros_map(library_map, out / "KTH_track" / "map.yaml")
    tracks, report = simulate(library, scaled(LIBRARY_DAY, scale), seed=SEEDS["library"] + seed, progress=progress)
    write_curated_csv(tracks, out / "KTH_track" / "kth_trajectory_data.csv.gz", length_unit="m")
    info["environments"]["mall"] = _describe(mall, mall_map, days, datasets.ATC_GRID_ORIGIN)
    info["environments"]["library"] = _describe(
        library, library_map, {"all": Scene(library, tracks, report)}, datasets.KTH_GRID_ORIGIN
    )
    info["demand"] = {
        "mall": {d: dataclasses.asdict(v) for d, v in MALL_DAYS.items()},
        "library": dataclasses.asdict(LIBRARY_DAY),
    }
    with atomic_path(out / datasets.SCENES_INFO) as tmp:
        tmp.write_text(json.dumps(info, indent=1))
    return info


def _describe(plan: FloorPlan, occupancy, days: dict[str, Scene], grid_origin) -> dict:
    grid = datasets.floor_field_grid(occupancy, grid_origin)
    out = {
        "area_m2": round(plan.area_m2, 1),
        "map_pixels": list(occupancy.grid.shape),
        "grid": grid.to_dict(),
    }
    per_day: dict[str, dict] = {}
    for day, scene in days.items():
        t = scene.tracks
        counts = np.asarray(transition_counts(grid, t.x, t.y, t.motion_angle))
        per_day[day] = {
            "observations": len(t),
            "trajectories": int(np.unique(t.person_id).size),
            "cells_with_observations": int((counts.sum(-1) > 0).sum()),
            "duration_s": round(float(t.time.max() - t.time.min()), 1),
            "mean_speed_m_s": round(float(np.nanmean(t.velocity)), 3),
            "simulation": dataclasses.asdict(scene.report),
        }
    out["days"] = per_day
    return out


def _jupedsim_version() -> str:
    import jupedsim

    return f"jupedsim {jupedsim.__version__}"
