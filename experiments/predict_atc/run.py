"""Motion prediction in the ATC mall to 60 s: BFF maps (prior, morning) against constant velocity and the client.

Afternoon shoppers (the hours' test files; all of them by default) are
predicted from their first 8 rows at 1 Hz. The morning maps are built from
every person of the morning hours, none of whom is predicted. The steps are
chosen on the people of the tuning hour (noon), who are in no map and not
predicted: for the prior rows over the prior (futures running on), for the
rows that end futures off the observed cells over the morning's observed
cells, with both lookups. The client's own CLiFF-map was built from the
whole day, the predicted people included; the morning BFF goes to the
client as its observed cells (the client scans every location at every
step: the whole 1 m map would take it half an hour); `pretrained:general`
was trained with this day's floor field, `pretrained:corpus` on simulated
buildings only.
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path
from typing import cast

import numpy as np

from bff_jax.errors import ConfigError
from bff_jax.io.maps import read_ros_map
from bff_jax.io.tracks import Tracks, read_headerless_csv
from bff_jax.predict.rollout import CHOOSE, Choose, Unmapped, Walls, constant_velocity
from bff_jax.predict.scores import Cases, displacement_errors, horizon_steps, prediction_cases
from experiments.common.prediction import (
    CV,
    Lookup,
    Map,
    Peer,
    Room,
    Step,
    check_room,
    cliff_map,
    cost,
    export,
    futures,
    map_grid,
    maps_from,
    peer_as_errors,
    prior_futures,
    prior_map,
    probe_peer,
    summary,
    write_results,
)
from experiments.common.rundir import RunDir
from experiments.predict_atc.config import Config

DAY, MAP, PEER_MAP = "atc-20121024", "atc-20121024/localization_grid.yaml", "cliff/atc-20121024-cliff.csv"
HORIZONS = (1.0, 5.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0)
CHOSEN_ON = (10.0, 20.0, 30.0)  # the horizons whose mean ADE the tuning hours' people minimise
MORNING, MORNING_TUNED, FF = (
    "BFF morning (prior + the morning's people), published step",
    "BFF morning, step chosen at noon",
    "floor field of the morning, published step",
)
SEEN_END, SEEN_END_TUNED = (
    "BFF morning, observed cells, published step, futures end off them (the client's rule)",
    "BFF morning, observed cells, step chosen at noon, futures end off them",
)
OWN_END, OWN_END_TUNED = (
    "bff_jax over the client's whole-day CLiFF-map, published step, futures end off it",
    "bff_jax over the client's whole-day CLiFF-map, step chosen at noon, futures end off it",
)
AT_OWN, AT_OWN_TUNED, AT_SEEN_TUNED = (
    "bff_jax, the client's step (locations), its whole-day CLiFF-map, published settings",
    "bff_jax, the client's step (locations), its whole-day CLiFF-map, step chosen at noon",
    "bff_jax, the client's step (locations), BFF morning's observed cells, step chosen at noon",
)
PEER_OWN, PEER_MORNING, PEER_CV = (
    "client, its own CLiFF-map of the whole day",
    "client, bff export of the morning BFF, observed cells",
    "client, constant velocity",
)


def shared_folder(config: Config) -> Path:
    """The `shared` folder; ConfigError where none is set."""
    if config.shared is None or not config.shared.strip():
        raise ConfigError("shared: the folder with atc-20121024/ is needed (e.g. --set shared=../shared/data)")
    return Path(config.shared)


def hour_files(config: Config, hours, parts) -> list[Path]:
    folder = shared_folder(config) / DAY / "hourly"
    files = [folder / f"atc-1024-{h}_{p}.csv" for h in hours for p in parts]
    found = [f for f in files if f.is_file()]
    missing = [h for h in hours if not any(f.is_file() for f in files if f.name.startswith(f"atc-1024-{h}_"))]
    if missing:
        raise ConfigError(f"hours {', '.join(map(str, missing))}: no hourly file in {folder}")
    return found


def read(files: list[Path]) -> Tracks:
    """Every row of the files (standing ones are part of a track)."""
    return Tracks.concatenate([read_headerless_csv(f, "m", "rad", 0.0) for f in files])


def cases_of(config: Config, tracks: Tracks, people: int) -> Cases:
    """The people the client's filter keeps, `people` of them drawn at random (0: all)."""
    cases = prediction_cases(tracks, config.observe, config.horizon, config.dt)
    if people and people < len(cases):
        keep = np.sort(np.random.default_rng(config.seeds[0]).choice(len(cases), people, replace=False))
        ids = cases.person_id[keep]
        cases = prediction_cases(tracks, config.observe, config.horizon, config.dt, people=ids)
    return cases


def prior_row(name: str, tuned: bool = False) -> str:
    step = "step chosen at noon" if tuned else "published step"
    return f"BFF prior {name.removeprefix('pretrained:')}, nobody observed, {step}"


def published_step(config: Config, lookup: Lookup = "cells") -> Step:
    """The client's step: its beta, no walls, futures ending where the map has no model (its radius, a
    squared distance, as metres for `lookup="locations"`)."""
    return Step(
        config.samples, config.dt, config.beta, walls="none", unmapped="end", lookup=lookup, radius=config.radius**0.5
    )


def tuned_step(
    config: Config, room: Room, m: Map, lookup: Lookup = "cells", unmapped: Unmapped = "walk"
) -> tuple[Step, dict]:
    """The step of the grids (sharpen, beta, walls, and for locations the choice rule) with the lowest `cost`
    on `room`'s people over the map `m`, futures ending as `unmapped` says, the rest as `published_step`."""
    horizons = horizon_steps(HORIZONS, config.dt, room.cases.truth.shape[1])
    single = np.zeros(len(room.cases), int)
    base = dataclasses.replace(published_step(config, lookup), unmapped=unmapped)
    chooses = CHOOSE if lookup == "locations" else ("observed",)
    costs, steps = {}, {}
    for s, b, w, c in itertools.product(config.sharpen_grid, config.beta_grid, config.walls_grid, chooses):
        name = f"{s:g},{b:g},{w}" + (f",{c}" if lookup == "locations" else "")
        steps[name] = dataclasses.replace(base, beta=b, sharpen=s, walls=cast(Walls, w), choose=cast(Choose, c))
        pred = futures(room, [m], single, config.seeds[0], steps[name])
        costs[name] = cost(summary(displacement_errors(pred, room.cases.truth), room.cases.valid, horizons), CHOSEN_ON)
    return steps[min(costs, key=lambda name: costs[name])], costs


def run(config: Config, workdir: Path) -> dict:
    shared = shared_folder(config)
    if config.peer is not None and config.peer_python is not None:
        probe_peer(config.peer, config.peer_python)
    occupancy = read_ros_map(shared / MAP)
    grid = map_grid(occupancy)
    morning = read(hour_files(config, config.map_hours, ("train", "test")))
    afternoon = read(hour_files(config, config.test_hours, ("test",)))
    if np.isin(afternoon.person_id, morning.person_id).any():
        raise ConfigError("test_hours: people of the afternoon are also in the morning's files")
    room = Room("atc", occupancy, 1.0, cases_of(config, afternoon, config.people), grid)
    noon = read(hour_files(config, config.tune_hours, ("test",)))
    if np.isin(noon.person_id, np.concatenate([morning.person_id, afternoon.person_id])).any():
        raise ConfigError("tune_hours: people of the tuning hours are also in the maps' or the predicted files")
    tune_room = Room("atc tuning hours", occupancy, 1.0, cases_of(config, noon, config.people), grid)
    for r in (room, tune_room):
        check_room(config, r)
    root = RunDir(workdir)
    root.path.mkdir(parents=True, exist_ok=True)
    c = room.cases
    horizons = horizon_steps(HORIZONS, config.dt, c.truth.shape[1])
    print(
        f"predict_atc: {len(c)} afternoon people, {c.truth.shape[1]} steps of {config.dt} s; morning maps from "
        f"{len(np.unique(morning.person_id)):,} people; steps chosen on {len(tune_room.cases)} other people"
    )
    priors = {name: prior_map(room, name, config.alpha) for name in config.priors}
    first = config.priors[0]
    bff, ff = maps_from(morning, grid, priors[first], config.alpha)
    seen = bff.only(ff.concentration > 0)
    own = cliff_map(shared / PEER_MAP, grid)
    tuned = {name: tuned_step(config, tune_room, m) for name, m in priors.items()}
    seen_tuned = tuned_step(config, tune_room, seen, unmapped="end")
    at_tuned = tuned_step(config, tune_room, seen, "locations", "end")
    single = np.zeros(len(c), int)
    published_end = published_step(config)
    published = dataclasses.replace(published_end, unmapped="walk")
    tuned_end, at_published, at_tuned_end = seen_tuned[0], published_step(config, "locations"), at_tuned[0]
    methods: dict[str, list[dict]] = {}
    seconds = []
    for seed in config.seeds:
        made, took = prior_futures(room, priors, {n: t[0] for n, t in tuned.items()}, seed, published, prior_row)
        seconds += took
        made[MORNING] = futures(room, [bff], single, seed, published)
        made[MORNING_TUNED] = futures(room, [bff], single, seed, tuned[first][0])
        made[FF] = futures(room, [ff], single, seed, published)
        made[SEEN_END] = futures(room, [seen], single, seed, published_end)
        made[SEEN_END_TUNED] = futures(room, [seen], single, seed, tuned_end)
        made[OWN_END] = futures(room, [own], single, seed, published_end)
        made[OWN_END_TUNED] = futures(room, [own], single, seed, tuned_end)
        made[AT_OWN] = futures(room, [own], single, seed, at_published)
        made[AT_OWN_TUNED] = futures(room, [own], single, seed, at_tuned_end)
        made[AT_SEEN_TUNED] = futures(room, [seen], single, seed, at_tuned_end)
        for name, pred in made.items():
            methods.setdefault(name, []).append(summary(displacement_errors(pred, c.truth), c.valid, horizons))
        print(f"predict_atc: seed {seed} done", flush=True)
    cv = constant_velocity(c.start, c.speed, c.heading, c.truth.shape[1], config.dt)
    methods = {CV: [summary(displacement_errors(cv, c.truth), c.valid, horizons)]} | methods
    peer = {}
    if config.peer is not None and config.peer_python is not None:
        data = root.path / "peer" / "afternoon_people.csv"  # the predicted people's rows: a derived file, not shipped
        data.parent.mkdir(parents=True, exist_ok=True)
        rows = afternoon[np.isin(afternoon.person_id, c.person_id)]
        write_headerless(rows, data)
        client = Peer(
            config.peer, config.peer_python, data, config.observe, config.horizon, config.beta, config.radius, config.dt
        )
        exports = root.path / "exports"
        exports.mkdir(exist_ok=True)
        maps: dict[str, Path | None] = {
            PEER_OWN: shared / PEER_MAP,
            PEER_MORNING: export(bff, grid, exports / "morning.csv", cells=ff.concentration > 0),
            PEER_CV: None,
        }
        for tag, (name, files) in zip(("own", "morning", "cvm"), maps.items()):
            record = client.errors(c, root.path, tag, files, single)
            methods[name] = [summary(peer_as_errors(record, c), c.valid, horizons)]
            peer[name] = {
                "wall_s": record["wall_s"],
                "skipped": len(record["skipped"]),
                "predicted": len(record["persons"]),
            }
    pairs = [(prior_row(first), CV), (prior_row(first, tuned=True), CV), (MORNING_TUNED, CV), (MORNING, PEER_OWN)]
    pairs += [(MORNING_TUNED, PEER_OWN), (PEER_MORNING, PEER_OWN), (SEEN_END, PEER_MORNING), (OWN_END, PEER_OWN)]
    pairs += [(SEEN_END_TUNED, PEER_OWN), (OWN_END_TUNED, PEER_OWN), (SEEN_END_TUNED, CV)]
    pairs += [(AT_OWN, PEER_OWN), (AT_OWN_TUNED, PEER_OWN), (AT_SEEN_TUNED, PEER_OWN), (AT_SEEN_TUNED, CV)]
    extra = {
        "settings": dataclasses.asdict(config),
        "tuned": {name: {"step": dataclasses.asdict(step), "costs": costs} for name, (step, costs) in tuned.items()},
        "tuned_observed_cells": {"step": dataclasses.asdict(seen_tuned[0]), "costs": seen_tuned[1]},
        "tuned_locations": {"step": dataclasses.asdict(at_tuned[0]), "costs": at_tuned[1]},
        "rollout_seconds": {"median": float(np.median(seconds)), "all": seconds},
        "peer": peer,
    }
    pred = futures(room, [bff], single, config.seeds[0], tuned[first][0])
    return write_results(root, methods, horizons, pairs, extra, (room, pred), "BFF morning")


def write_headerless(tracks: Tracks, path: Path) -> Path:
    """Rows as the client reads them: time, person_id, x, y, velocity, motion_angle, no header, by person."""
    order = np.lexsort((tracks.time, tracks.person_id))
    cols = [tracks.time, tracks.person_id, tracks.x, tracks.y, tracks.velocity, tracks.motion_angle]
    np.savetxt(
        path,
        np.column_stack([np.asarray(a, np.float64)[order] for a in cols]),
        fmt=["%.3f", "%d", "%.4f", "%.4f", "%.4f", "%.5f"],
        delimiter=",",
    )
    return path
