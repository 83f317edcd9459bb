"""Motion prediction in the THÖR3 room: BFF maps (prior only, cross-fitted) against constant velocity and the client.

Each of the run's 90 people (the client's filter) is predicted from their
first 8 rows, 20 futures to 12 s at 0.4 s steps. Cross-fitted maps of a
person are built from every other person of the run (folds by person), so
nobody is scored by a map that saw them. The step's sharpening and beta are
chosen on other scenes' people (ETH, hotel, Zara: the same 2.5 Hz). The
client's own CLiFF-map of the room was built from THÖR3 runs its source
does not name, possibly these people; `pretrained:general` was trained
with THÖR3's floor field, `pretrained:corpus` on simulated buildings only.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from bff_jax.errors import ConfigError
from bff_jax.grid import Grid
from bff_jax.io import registry
from bff_jax.io.tracks import Tracks, read_headerless_csv
from bff_jax.predict.rollout import constant_velocity
from bff_jax.predict.scores import Cases, displacement_errors, horizon_steps, prediction_cases
from experiments.common.prediction import (
    CV,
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
from experiments.predict_thor3.config import Config

SCENE = "thor3"
HORIZONS = (1.2, 2.4, 4.8, 8.0, 10.0, 12.0)
CHOSEN_ON = (4.8, 8.0, 10.0)  # the horizons whose mean ADE the other scenes' people minimise
TRACKS, PEER_MAP = "thor/thor3_exp-3-run-2.csv", "cliff/thor3_cliff.csv"
CROSS, CROSS_TUNED, WEIGHTED, FF = (
    "BFF cross-fitted (prior + the other people), published step",
    "BFF cross-fitted, step chosen on other scenes",
    "BFF cross-fitted, published step weighted by N + alpha",
    "floor field cross-fitted (the other people), published step",
)
SEEN_END, SEEN_END_TUNED = (
    "BFF cross-fitted, observed cells, published step, futures end off them (the client's rule)",
    "BFF cross-fitted, observed cells, step chosen on other scenes, futures end off them",
)
OWN_END, OWN_END_TUNED = (
    "bff_jax over the client's CLiFF-map (0.5 m cells), published step, futures end off it",
    "bff_jax over the client's CLiFF-map (0.5 m cells), step chosen on other scenes, futures end off it",
)
AT_OWN, AT_SEEN_TUNED = (
    "bff_jax, the client's step (locations), its CLiFF-map, published settings",
    "bff_jax, the client's step (locations), cross-fitted BFF's observed cells, step chosen on other scenes",
)
# The step's choices, measured on the first prior with the chosen step (whose own are uniform, resample).
ABLATIONS: dict[str, Callable[[Step], Step]] = {
    "bin centres": lambda s: dataclasses.replace(s, within="centre"),
    "walls walked through": lambda s: dataclasses.replace(s, walls="none"),
    "stopped at walls": lambda s: dataclasses.replace(s, walls="stop"),
}
PEER_OWN, PEER_CROSS, PEER_SEEN, PEER_PRIOR, PEER_CV = (
    "client, its own CLiFF-map",
    "client, bff export of the cross-fitted BFF",
    "client, bff export of the cross-fitted BFF, observed cells",
    "client, bff export of the prior",
    "client, constant velocity",
)


def load_room(config: Config, name: str) -> tuple[Room, Tracks]:
    """A registry scene with every row (standing ones are part of a track), at the configured step; THÖR3's
    rows as its file has them (the client reads the file: the same person ids)."""
    if config.shared is None:
        raise ConfigError("shared: the folder with the scenes is needed (e.g. --set shared=../shared/data)")
    entry = registry.entry(name)
    if abs(1 / entry.rate_hz - config.dt) > 0.05 * config.dt:
        raise ConfigError(f"{name}: recorded at {entry.rate_hz:g} Hz, not one row per dt = {config.dt:g} s")
    scene = registry.load_scene(name, config.shared, min_speed=0.0)
    tracks = read_headerless_csv(Path(config.shared) / TRACKS, "m", "rad", 0.0) if name == SCENE else scene.tracks
    cases = prediction_cases(tracks, config.observe, config.horizon, config.dt)
    return Room(name, scene.occupancy, entry.unknown, cases, map_grid(scene.occupancy)), tracks


def step_of(config: Config, **changes) -> Step:
    return dataclasses.replace(Step(config.samples, config.dt, config.beta), **changes)


def fold_of(cases: Cases, folds: int) -> np.ndarray:
    """(people,) the cross-fitting fold of each person: every `folds`-th in order of person id."""
    return np.argsort(np.argsort(cases.person_id)) % folds


def fold_maps(config: Config, room: Room, t: Tracks, prior: Map, fold) -> tuple[list[Map], list[Map]]:
    """Per fold, (BFF posterior, floor field) from every person of the run outside the fold."""
    out = [
        maps_from(t[~np.isin(t.person_id, room.cases.person_id[fold == f])], room.grid, prior, config.alpha)
        for f in range(config.folds)
    ]
    return [b for b, _ in out], [f for _, f in out]


def tuned_step(config: Config, prior: str) -> tuple[Step, dict]:
    """The (sharpen, beta) of the grids with the lowest mean over the `tune_on` scenes of their `cost`, each
    scene's people predicted with the prior's map of it (nobody observed); and every grid point's costs."""
    costs: dict = {}
    for name in config.tune_on:
        room, _ = load_room(config, name)
        check_room(config, room)
        m = prior_map(room, prior, config.alpha)
        horizons = horizon_steps(HORIZONS, config.dt, room.cases.truth.shape[1])
        single = np.zeros(len(room.cases), int)
        for s in config.sharpen_grid:
            for b in config.beta_grid:
                pred = futures(room, [m], single, config.seeds[0], step_of(config, sharpen=s, beta=b))
                rows = summary(displacement_errors(pred, room.cases.truth), room.cases.valid, horizons)
                costs.setdefault(f"{s:g},{b:g}", {})[name] = cost(rows, CHOSEN_ON)
    best = min(costs, key=lambda sb: float(np.mean(list(costs[sb].values()))))
    s, b = (float(v) for v in best.split(","))
    return step_of(config, sharpen=s, beta=b), costs


def prior_row(name: str, tuned: bool = False) -> str:
    step = "step chosen on other scenes" if tuned else "published step"
    return f"BFF prior {name.removeprefix('pretrained:')}, nobody observed, {step}"


def run(config: Config, workdir: Path) -> dict:
    if config.peer is not None and config.peer_python is not None:
        probe_peer(config.peer, config.peer_python)
    room, tracks = load_room(config, SCENE)
    root = RunDir(workdir)
    root.path.mkdir(parents=True, exist_ok=True)
    c = room.cases
    check_room(config, room)
    if config.folds > len(c):
        raise ConfigError(f"folds: {config.folds} folds of {len(c)} people; at most one fold a person")
    horizons = horizon_steps(HORIZONS, config.dt, c.truth.shape[1])
    print(f"predict_thor3: {len(c)} people ({c.skipped} left out), {c.truth.shape[1]} steps of {config.dt} s")
    priors = {name: prior_map(room, name, config.alpha) for name in config.priors}
    tuned = {name: tuned_step(config, name) for name in config.priors}
    for name, (step, _) in tuned.items():
        print(f"predict_thor3: {name}: on {', '.join(config.tune_on)}: sharpen {step.sharpen:g}, beta {step.beta:g}")
    first = config.priors[0]
    fold = fold_of(c, config.folds)
    bff, ff = fold_maps(config, room, tracks, priors[first], fold)
    seen = [b.only(f.concentration > 0) for b, f in zip(bff, ff)]
    x0, x1, y0, y1 = room.occupancy.grid.extent
    own = cliff_map(Path(str(config.shared)) / PEER_MAP, Grid.covering(x0, y0, x1, y1, 0.5))
    single = np.zeros(len(c), int)
    published = step_of(config)
    published_end, tuned_end = (dataclasses.replace(st, unmapped="end") for st in (published, tuned[first][0]))
    reach = config.radius**0.5  # the client compares a squared distance with its radius
    at_published = dataclasses.replace(published_end, walls="none", lookup="locations", radius=reach)
    at_tuned = dataclasses.replace(tuned_end, lookup="locations", radius=reach)
    methods: dict[str, list[dict]] = {}
    seconds = []
    for seed in config.seeds:
        made, took = prior_futures(room, priors, {n: t[0] for n, t in tuned.items()}, seed, published, prior_row)
        seconds += took
        made[CROSS] = futures(room, bff, fold, seed, published)
        made[CROSS_TUNED] = futures(room, bff, fold, seed, tuned[first][0])
        made[WEIGHTED] = futures(room, bff, fold, seed, step_of(config, confidence_half=config.confidence_half))
        made[FF] = futures(room, ff, fold, seed, published)
        made[SEEN_END] = futures(room, seen, fold, seed, published_end)
        made[SEEN_END_TUNED] = futures(room, seen, fold, seed, tuned_end)
        made[OWN_END] = futures(room, [own], single, seed, published_end)
        made[OWN_END_TUNED] = futures(room, [own], single, seed, tuned_end)
        made[AT_OWN] = futures(room, [own], single, seed, at_published)
        made[AT_SEEN_TUNED] = futures(room, seen, fold, seed, at_tuned)
        tuned_first = tuned[first][0]
        for label, change in ABLATIONS.items():
            made[f"{prior_row(first, tuned=True)}, {label}"] = futures(
                room, [priors[first]], single, seed, change(tuned_first)
            )
        for name, pred in made.items():
            methods.setdefault(name, []).append(summary(displacement_errors(pred, c.truth), c.valid, horizons))
        print(f"predict_thor3: seed {seed} done", flush=True)
    cv = constant_velocity(c.start, c.speed, c.heading, c.truth.shape[1], config.dt)
    methods = {CV: [summary(displacement_errors(cv, c.truth), c.valid, horizons)]} | methods
    peer = {}
    if config.peer is not None and config.peer_python is not None:
        client = Peer(
            config.peer, config.peer_python, Path(str(config.shared)) / TRACKS, config.observe, config.horizon,
            config.beta, config.radius, config.dt,
        )  # fmt: skip
        exports = root.path / "exports"
        exports.mkdir(exist_ok=True)
        maps: dict[str, list[Path] | Path | None] = {
            PEER_OWN: Path(str(config.shared)) / PEER_MAP,
            PEER_CROSS: [export(m, room.grid, exports / f"cross_{f}.csv") for f, m in enumerate(bff)],
            PEER_SEEN: [
                export(m, room.grid, exports / f"seen_{f}.csv", cells=floor.concentration > 0)
                for f, (m, floor) in enumerate(zip(bff, ff))
            ],
            PEER_PRIOR: export(priors[first], room.grid, exports / "prior.csv"),
            PEER_CV: None,
        }
        for tag, (name, files) in zip(("own", "cross", "seen", "prior", "cvm"), maps.items()):
            record = client.errors(c, root.path, tag, files, fold)
            methods[name] = [summary(peer_as_errors(record, c), c.valid, horizons)]
            peer[name] = {"wall_s": record["wall_s"], "skipped": record["skipped"], "predicted": len(record["persons"])}
    pairs = [(prior_row(first), CV), (prior_row(first, tuned=True), CV), (CROSS, PEER_OWN), (CROSS_TUNED, PEER_OWN)]
    pairs += [(PEER_CROSS, PEER_OWN), (PEER_SEEN, PEER_OWN), (PEER_CV, CV), (SEEN_END, PEER_SEEN)]
    pairs += [(SEEN_END_TUNED, PEER_OWN), (OWN_END, PEER_OWN), (OWN_END_TUNED, PEER_OWN)]
    pairs += [(AT_OWN, PEER_OWN), (AT_SEEN_TUNED, PEER_OWN)]
    extra = {
        "settings": dataclasses.asdict(config),
        "tuned": {name: {"step": dataclasses.asdict(step), "costs": costs} for name, (step, costs) in tuned.items()},
        "rollout_seconds": {"median": float(np.median(seconds)), "all": seconds},
        "peer": peer,
    }
    pred = futures(room, [priors[first]], single, config.seeds[0], tuned[first][0])
    return write_results(root, methods, horizons, pairs, extra, (room, pred), "BFF prior, nobody observed")
