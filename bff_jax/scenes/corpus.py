"""A corpus of procedural buildings with simulated crowds, written compactly for training and evaluation.

Building i of a corpus with seed s is drawn from the generator seeded with
(s, i): its family (the families in turn), its plan, its demand and its
tracker's sampling period, so a corpus is deterministic in (seed, n) and a
building does not change when n grows. The layout is `bff_jax.io.corpus`'s.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from bff_jax._files import atomic_path
from bff_jax.errors import InputError
from bff_jax.floor_field import transition_counts
from bff_jax.io import corpus as layout
from bff_jax.io.datasets import floor_field_grid
from bff_jax.io.maps import write_ros_map
from bff_jax.io.tracks import read_curated_csv, write_curated_csv
from bff_jax.realism import COMMON_PERIOD, learning_speed, resample_index
from bff_jax.scenes.crowd import Demand, simulate
from bff_jax.scenes.generator import generate
from bff_jax.scenes.plans import FloorPlan, rasterize
from bff_jax.scenes.validity import check_map

ORDER = ("corridors", "hall", "street", "reading_room", "station", "lab")
MAP_RESOLUTION = 0.05
PEOPLE_PER_M2 = (0.15, 1.0)  # people per walkable m2 over a building's simulated period
PEOPLE_RANGE = (150, 1500)  # the demand cap
MAX_PHASES = 4  # times of day: 1 to 4 parts of the period, each with its own flows
PHASE_SIGMA = (0.3, 2.0)  # spread (log-normal sigma) of a place's rate and weight between phases
TARGET_OBSERVATIONS_PER_PERSON = 40  # at 1 Hz: the stated target is this times the people


@dataclasses.dataclass(frozen=True)
class Draw:
    """Everything drawn for one building before it is simulated."""

    name: str
    family: str
    plan: FloorPlan
    rejected_plans: int
    demand: Demand
    sample_period: float
    seed: tuple[int, int]


def draw_demand(rng: np.random.Generator, plan: FloorPlan, people: int) -> Demand:
    """A demand for the plan expecting about `people` arrivals (groups count as one arrival).

    Every behaviour is drawn from a range: arrival rate, how concentrated the
    flows are, browsing, wandering, standing, queuing, groups, speeds, time
    gaps, and 1 to `MAX_PHASES` phases whose flows differ (the same number
    of people in each).
    """
    rate = float(rng.uniform(0.15, 1.0))
    sources = sorted(plan.entrances)
    spread = float(rng.uniform(0.3, 3.0))  # low: a few main flows; high: everybody everywhere
    shares = rng.dirichlet(np.full(len(sources) + bool(plan.shops), spread))
    exits = rng.dirichlet(np.full(len(sources) + bool(plan.shops), spread))
    browse = {name: float(rng.gamma(0.7)) + 0.05 for name in sorted(plan.browse)}
    base = {name: float(s) for name, s in zip(sources, shares)} | ({"shops": float(shares[-1])} if plan.shops else {})
    phases = []
    sigma = float(rng.uniform(*PHASE_SIGMA))
    for _ in range(int(rng.integers(1, MAX_PHASES + 1))):
        factor = {name: float(rng.lognormal(0.0, sigma)) for name in base}
        scale = sum(base.values()) / sum(base[k] * f for k, f in factor.items())  # the same people per phase
        phases.append({k: round(f * scale, 4) for k, f in factor.items()})
    return Demand(
        duration_s=round(people / rate, 1),
        entrance_rates={name: rate * float(s) for name, s in zip(sources, shares)},
        shop_rate=rate * float(shares[-1]) if plan.shops else 0.0,
        exit_weights={name: float(w) for name, w in zip(sources, exits)},
        shop_weight=float(exits[-1]) if plan.shops else 0.0,
        browse_probability=float(rng.uniform(0.1, 0.7)),
        max_browse=int(rng.integers(1, 4)),
        browse_weights=browse,
        wander_probability=float(rng.uniform(0.0, 0.6)),
        stand_probability=float(rng.uniform(0.0, 0.4)),
        stand_s=(2.0, float(rng.uniform(10, 60))),
        queue_probability=float(rng.uniform(0.2, 0.7)) if plan.queues else 0.0,
        service_s=float(rng.uniform(3, 12)),
        group_probability=float(rng.uniform(0.0, 0.4)),
        max_group=int(rng.integers(2, 5)),
        speed_mean=float(rng.uniform(1.1, 1.45)),
        speed_sd=float(rng.uniform(0.15, 0.3)),
        time_gap=(0.6, float(rng.uniform(0.9, 1.6))),
        phases=tuple(phases) if len(phases) > 1 else (),
    )


def draw(seed: int, index: int, people_scale: float = 1.0) -> Draw:
    """Building `index` of the corpus with `seed`: family, plan, demand and sampling period."""
    family = ORDER[index % len(ORDER)]
    plan, rejected = generate(family, (seed, index))
    name = f"{index:03d}-{family}"
    plan = dataclasses.replace(plan, name=name)
    rng = np.random.default_rng((seed, index, 1))
    density = float(rng.uniform(*PEOPLE_PER_M2))
    people = int(np.clip(density * plan.area_m2, *PEOPLE_RANGE) * people_scale)
    demand = draw_demand(rng, plan, max(people, 2))
    period = round(float(rng.uniform(0.2, 1.0)) / 0.05) * 0.05
    return Draw(name, family, plan, rejected, demand, round(period, 2), (seed, index))


def roles(n: int) -> list[str]:
    """Each building's role: the last few "test" (never trained on), the few before "validation", the rest "train"."""
    if n < 3:
        raise InputError(f"n: a corpus needs at least 3 buildings (train, validation, test), got {n}")
    held = max(1, min(5, n // 8))
    return ["train"] * (n - 2 * held) + ["validation"] * held + ["test"] * held


def build_one(d: Draw, out: Path, role: str, progress: bool = False) -> dict:
    """Simulate one building and write its folder; returns its metadata."""
    started = time.perf_counter()
    occupancy = rasterize(d.plan, MAP_RESOLUTION)
    cut_off = check_map(occupancy, d.name)
    tracks, report = simulate(
        d.plan,
        d.demand,
        seed=int(np.random.default_rng(d.seed).integers(2**31)),
        sample_period=d.sample_period,
        progress=progress,
    )
    grid = floor_field_grid(occupancy, occupancy.origin, 1.0)
    folder = out / d.name
    folder.mkdir(parents=True, exist_ok=True)
    # The 1 Hz tracks go through the CSV's precision first, so that the stored tracks give the stored counts.
    kept = folder / layout.TRACKS
    write_curated_csv(tracks[resample_index(tracks.person_id, tracks.time, COMMON_PERIOD)], kept, length_unit="m")
    moving_common = read_curated_csv(kept, length_unit="m", min_speed=layout.MIN_SPEED)
    if role not in layout.TRACK_ROLES:
        kept.unlink()
    moving = tracks[tracks.velocity >= layout.MIN_SPEED]
    counts = np.asarray(transition_counts(grid, moving.x, moving.y, moving.motion_angle))
    counts_common = np.asarray(transition_counts(grid, moving_common.x, moving_common.y, moving_common.motion_angle))
    t = moving_common
    speed = learning_speed(grid, t.person_id, t.x, t.y, t.motion_angle) if len(t) else None
    write_ros_map(occupancy, folder / layout.MAP_YAML, image_name=layout.MAP_IMAGE)
    with atomic_path(folder / layout.COUNTS) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, counts=counts.astype(np.int32), counts_1hz=counts_common.astype(np.int32))
    meta: dict[str, Any] = {
        "name": d.name,
        "family": d.family,
        "role": role,
        "seed": list(d.seed),
        "rejected_plans": d.rejected_plans,
        "area_m2": round(d.plan.area_m2, 1),
        "size_m": [d.plan.bounds[2] - d.plan.bounds[0], d.plan.bounds[3] - d.plan.bounds[1]],
        "map": {"resolution": MAP_RESOLUTION, "pixels": list(occupancy.values.shape), "cut_off_free_pixels": cut_off},
        "grid": grid.to_dict(),
        "places": {
            "entrances": len(d.plan.entrances),
            "rooms": len(d.plan.shops),
            "stops": len(d.plan.browse),
            "queues": len(d.plan.queues),
        },
        "demand": dataclasses.asdict(d.demand),
        "sample_period_s": d.sample_period,
        "simulation": dataclasses.asdict(report),
        "observations": len(moving),
        "slow_observations": len(tracks) - len(moving),
        "observations_1hz": len(moving_common),
        "people": int(np.unique(tracks.person_id).size),
        "target_observations_1hz": TARGET_OBSERVATIONS_PER_PERSON * report.people,
        "cells_with_observations": int((counts.sum(-1) > 0).sum()),
        "realism_1hz": speed.to_dict() if speed else None,
        "seconds": round(time.perf_counter() - started, 1),
    }
    with atomic_path(folder / layout.META) as tmp:
        tmp.write_text(json.dumps(meta, indent=1))
    return meta


def build_corpus(out: str | Path, n: int, seed: int = 0, people_scale: float = 1.0, progress: bool = True) -> dict:
    """Draw, simulate and write `n` buildings under `out`, then the index; returns the index.

    Buildings already written with the same draw (name, seed and demand in
    their metadata) are kept, so an interrupted run resumes.
    """
    if not 0 < people_scale <= 1:
        raise InputError(f"people_scale: must lie in (0, 1], got {people_scale}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    role_of = roles(n)
    metas = []
    bar = tqdm(range(n), desc="buildings", unit="building", disable=not progress)
    for i in bar:
        d = draw(seed, i, people_scale)
        bar.set_postfix(building=d.name, refresh=True)
        meta = _existing(out / d.name, d)
        if meta is None or meta["role"] != role_of[i]:
            _clear(out / d.name)
            meta = build_one(d, out, role_of[i])
        metas.append(meta)
    index = {
        "format": layout.FORMAT,
        "seed": seed,
        "n": n,
        "people_scale": people_scale,
        "simulator": _jupedsim_version(),
        "common_period_s": COMMON_PERIOD,
        "buildings": [{k: m[k] for k in ("name", "family", "role")} for m in metas],
    }
    with atomic_path(out / layout.INDEX) as tmp:
        tmp.write_text(json.dumps(index, indent=1))
    return index


def _existing(folder: Path, d: Draw) -> dict | None:
    path = folder / layout.META
    if not path.is_file() or not (folder / layout.COUNTS).is_file():
        return None
    meta = json.loads(path.read_text())
    if meta.get("role") in layout.TRACK_ROLES and not (folder / layout.TRACKS).is_file():
        return None
    same = meta.get("seed") == list(d.seed) and meta.get("demand") == json.loads(
        json.dumps(dataclasses.asdict(d.demand))
    )
    return meta if same else None


def _clear(folder: Path) -> None:
    for name in (layout.META, layout.COUNTS, layout.TRACKS, layout.MAP_YAML, layout.MAP_IMAGE):
        (folder / name).unlink(missing_ok=True)


def _jupedsim_version() -> str:
    import jupedsim

    return f"jupedsim {jupedsim.__version__}"
