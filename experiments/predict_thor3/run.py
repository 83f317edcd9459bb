"""Motion prediction in the THÖR3 room: BFF maps (prior only, cross-fitted) against constant velocity and the client.

Each of the run's 90 people (the client's filter) is predicted from their
first 8 rows, 20 futures to 12 s at 0.4 s steps. Cross-fitted maps of a
person are built from every other person of the run (folds by person), so
nobody is scored by a map that saw them; the prior saw nobody of the room.
The client's own CLiFF-map of the room was built from THÖR3 runs its source
does not name, possibly these people.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import time
from pathlib import Path

import jax
import numpy as np

from bff_jax import plots
from bff_jax.cliff_maps import cliff_from_probabilities
from bff_jax.defaults import DEFAULT_MIN_SPEED
from bff_jax.errors import ConfigError
from bff_jax.floor_field import floor_field, transition_counts
from bff_jax.grid import Grid
from bff_jax.io import registry
from bff_jax.io.cliff import write_cliff_csv
from bff_jax.io.maps import OccupancyMap
from bff_jax.io.tracks import Tracks
from bff_jax.posterior import posterior
from bff_jax.predict.rollout import concentration_confidence, constant_velocity, motion_map, rollout
from bff_jax.predict.scores import (
    Cases,
    displacement_errors,
    horizon_errors,
    horizon_steps,
    paired_interval,
    prediction_cases,
)
from bff_jax.prior.prior_maps import prior_map_from_checkpoint
from experiments.common.rundir import RunDir, run_dir
from experiments.predict_thor3.config import Config

HORIZONS = (1.2, 2.4, 4.8, 8.0, 10.0, 12.0)
CHOSEN_ON = (4.8, 8.0, 10.0)  # the horizons whose mean ADE one half of the people minimises for the other
TRACKS, PEER_MAP = "thor/thor3_exp-3-run-2.csv", "cliff/thor3_cliff.csv"
SCENE = "thor3"
CV, CROSS, CROSS_TUNED, WEIGHTED, FF = (
    "constant velocity",
    "BFF cross-fitted (prior + the other people), published step",
    "BFF cross-fitted, step chosen on other scenes",
    "BFF cross-fitted, published step weighted by N + alpha",
    "floor field cross-fitted (the other people), published step",
)
PEER_OWN, PEER_CROSS, PEER_PRIOR, PEER_CV = (
    "client, its own CLiFF-map",
    "client, bff export of the cross-fitted BFF",
    "client, bff export of the prior",
    "client, constant velocity",
)


@dataclasses.dataclass(frozen=True)
class Room:
    """A scene: its map and what its unknown space is, every row of its people, the people to predict and the
    1 m grid of the maps."""

    name: str
    occupancy: OccupancyMap
    unknown: float
    tracks: Tracks
    cases: Cases
    grid: Grid


@dataclasses.dataclass(frozen=True)
class Map:
    """A map of one fold: (rows, cols, k) probabilities (zero where no model) and (rows, cols) concentration."""

    probabilities: np.ndarray
    concentration: np.ndarray


def load_room(config: Config, name: str) -> Room:
    """A registry scene with every row (standing ones are part of a track), at the configured step."""
    if config.shared is None:
        raise ConfigError("shared: the folder with the scenes is needed (e.g. --set shared=../shared/data)")
    entry = registry.entry(name)
    if abs(1 / entry.rate_hz - config.dt) > 0.05 * config.dt:
        raise ConfigError(f"{name}: recorded at {entry.rate_hz:g} Hz, not one row per dt = {config.dt:g} s")
    scene = registry.load_scene(name, config.shared, min_speed=0.0)
    cases = prediction_cases(scene.tracks, config.observe, config.horizon, config.dt)
    x0, x1, y0, y1 = scene.occupancy.grid.extent
    grid = Grid.covering(x0, y0, x1, y1, 1.0)
    return Room(name, scene.occupancy, entry.unknown, scene.tracks, cases, grid)


def prior_map(config: Config, room: Room, name: str) -> Map:
    """The prior set's map of the room (at the set's best resolution), no model where not computed."""
    run = run_dir(name)
    resolution = run.best_resolution()
    pm = prior_map_from_checkpoint(
        run.prior_dir(resolution), room.occupancy, room.grid, resolution, unknown=room.unknown, progress=False
    )
    p = np.where(pm.computed[..., None], pm.prior, 0.0).astype(np.float32)
    return Map(p, np.full(room.grid.shape, config.alpha))


def fold_of(cases: Cases, folds: int) -> np.ndarray:
    """(people,) the cross-fitting fold of each person: every `folds`-th in order of person id."""
    return np.argsort(np.argsort(cases.person_id)) % folds


def fold_maps(config: Config, room: Room, prior: Map, fold: np.ndarray) -> tuple[list[Map], list[Map]]:
    """Per fold, (BFF posterior, floor field) from the rows of every person outside the fold (standing rows out)."""
    t = room.tracks
    moving = t.velocity >= DEFAULT_MIN_SPEED
    bff, ff = [], []
    for f in range(config.folds):
        others = moving & ~np.isin(t.person_id, room.cases.person_id[fold == f])
        counts = np.asarray(transition_counts(room.grid, t.x[others], t.y[others], t.motion_angle[others], 8))
        n = counts.sum(-1)
        modelled = prior.probabilities.sum(-1) > 0
        post = np.asarray(posterior(np.where(modelled[..., None], prior.probabilities, 1 / 8), counts, config.alpha))
        bff.append(Map(np.where((modelled | (n > 0))[..., None], post, 0.0), n + config.alpha))
        ff.append(Map(np.where((n > 0)[..., None], np.asarray(floor_field(counts)), 0.0), n.astype(np.float64)))
    return bff, ff


def futures(
    config: Config,
    room: Room,
    maps: list[Map],
    fold: np.ndarray,
    seed: int,
    *,
    beta: float | None = None,
    sharpen: float = 1.0,
    confidence_half: float | None = None,
) -> np.ndarray:
    """(people, samples, steps, 2): each fold's people rolled out over their fold's map (one map: everyone's),
    with the configured beta unless given."""
    c = room.cases
    steps = c.truth.shape[1]
    out = np.zeros((len(c), config.samples, steps, 2), np.float32)
    for f in np.unique(fold):
        m = maps[f if len(maps) > 1 else 0]
        confidence = None if confidence_half is None else concentration_confidence(m.concentration, confidence_half)
        mod = motion_map(m.probabilities, room.grid, room.occupancy, room.unknown, confidence, sharpen)
        sel = fold == f
        out[sel] = np.asarray(
            rollout(
                jax.random.key(seed),
                mod,
                c.person_id[sel],
                c.start[sel],
                c.speed[sel],
                c.heading[sel],
                steps=steps,
                samples=config.samples,
                dt=config.dt,
                beta=config.beta if beta is None else beta,
            )
        )
    return out


def cost(errors: np.ndarray, valid: np.ndarray, people: np.ndarray, horizons: dict[float, int]) -> float:
    """Mean over `CHOSEN_ON` of the mean ADE of `people` (a mask) whose truth reaches each horizon."""
    values = []
    for h in CHOSEN_ON:
        ade = horizon_errors(errors, valid, horizons[h])["ade_mean"][people]
        values.append(np.nanmean(ade))
    return float(np.mean(values))


def tuned_step(config: Config, prior: str) -> tuple[dict, dict]:
    """(sharpen, beta) of the grids with the lowest mean over the `tune_on` scenes of their `cost`, with the
    prior's map of each scene and nobody observed; and every grid point's costs."""
    costs: dict = {}
    for name in config.tune_on:
        room = load_room(config, name)
        m = prior_map(config, room, prior)
        horizons = horizon_steps(HORIZONS, config.dt, room.cases.truth.shape[1])
        single = np.zeros(len(room.cases), int)
        everyone = np.ones(len(room.cases), bool)
        for s in config.sharpen_grid:
            for b in config.beta_grid:
                pred = futures(config, room, [m], single, config.seeds[0], sharpen=s, beta=b)
                e = displacement_errors(pred, room.cases.truth)
                costs.setdefault(f"{s:g},{b:g}", {})[name] = cost(e, room.cases.valid, everyone, horizons)
    best = min(costs, key=lambda sb: float(np.mean(list(costs[sb].values()))))
    s, b = (float(v) for v in best.split(","))
    return {"sharpen": s, "beta": b}, costs


def peer_errors(config: Config, room: Room, workdir: Path, method: str, maps: list[Path] | Path | None, fold) -> dict:
    """person id -> the client's per-sample error lists (metres per step), from its own loop (`run_cliff_lhmp.py`)."""
    out = workdir / "peer"
    out.mkdir(parents=True, exist_ok=True)
    tag = {PEER_OWN: "own", PEER_CROSS: "cross", PEER_PRIOR: "prior", PEER_CV: "cvm"}[method]
    persons = out / "persons.txt"
    persons.write_text(" ".join(str(p) for p in room.cases.person_id) + "\n")
    errors = out / f"{tag}_errors.json"
    command = [str(config.peer_python), str(Path(str(config.peer)) / "run_cliff_lhmp.py")]
    command += ["--data", str(Path(str(config.shared)) / TRACKS), "--persons", str(persons)]
    command += ["--out", str(out / f"{tag}_rows.csv"), "--errors", str(errors)]
    command += ["--observe", str(config.observe), "--horizon", f"{config.horizon:g}", "--beta", f"{config.beta:g}"]
    command += ["--radius", f"{config.radius:g}", "--dt", f"{config.dt:g}"]
    if method == PEER_CV:
        command += ["--method", "cvm"]
    elif isinstance(maps, list):
        per_person = {str(p): str(maps[f]) for p, f in zip(room.cases.person_id, fold)}
        (out / f"{tag}_maps.json").write_text(json.dumps(per_person))
        command += ["--method", "mod", "--mod-per-person", str(out / f"{tag}_maps.json")]
    else:
        command += ["--method", "mod", "--mod", str(maps)]
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise ConfigError(f"the peer client failed ({' '.join(command)}): {done.stderr.strip()[-500:]}")
    record = json.loads(errors.read_text())
    record["wall_s"] = time.perf_counter() - started
    return record


def peer_as_errors(record: dict, cases: Cases) -> tuple[np.ndarray, np.ndarray]:
    """((people, samples, steps) the client's errors, NaN where a sample stopped; (people, steps) reached)."""
    steps = cases.truth.shape[1]
    samples = max((len(v["errors"]) for v in record["persons"].values()), default=1)
    e = np.full((len(cases), samples, steps), np.nan)
    for i, pid in enumerate(cases.person_id):
        for s, row in enumerate(record["persons"].get(str(pid), {"errors": []})["errors"]):
            e[i, s, : min(len(row), steps)] = row[:steps]
    return e, np.isfinite(e).any(1)


def summary(errors: np.ndarray, valid: np.ndarray, horizons: dict[float, int]) -> dict[float, dict]:
    """horizon -> per-person ADE and FDE (mean over samples, best of them): NaN where no pair."""
    out = {}
    for h, n in horizons.items():
        if np.isnan(errors).any():  # the client's samples stop: average those still running, as it does
            e = errors[:, :, :n]
            running = np.isfinite(e).all(-1)
            ade, fde = np.where(running, e.mean(-1), np.nan), np.where(running, e[:, :, -1], np.nan)
            with np.errstate(all="ignore"):
                row = {
                    "ade_mean": np.nanmean(ade, 1),
                    "ade_best": np.nanmin(np.where(running, ade, np.inf), 1),
                    "fde_mean": np.nanmean(fde, 1),
                    "fde_best": np.nanmin(np.where(running, fde, np.inf), 1),
                }
            ok = valid[:, n - 1] & running.any(1)
            out[h] = {k: np.where(ok, v, np.nan) for k, v in row.items()}
        else:
            out[h] = horizon_errors(errors, valid, n)
    return out


def run(config: Config, workdir: Path) -> dict:
    room = load_room(config, SCENE)
    root = RunDir(workdir)
    root.path.mkdir(parents=True, exist_ok=True)
    c = room.cases
    horizons = horizon_steps(HORIZONS, config.dt, c.truth.shape[1])
    print(
        f"predict_thor3: {len(c)} people ({c.skipped} left out), {c.truth.shape[1]} steps of {config.dt} s"
    )
    priors = {name: prior_map(config, room, name) for name in config.priors}
    tuned = {name: tuned_step(config, name) for name in config.priors}
    for name, (step, _) in tuned.items():
        print(f"predict_thor3: {name}: step chosen on {', '.join(config.tune_on)}: {step}")
    first = config.priors[0]
    fold = fold_of(c, config.folds)
    bff, ff = fold_maps(config, room, priors[first], fold)
    single = np.zeros(len(c), int)
    methods: dict[str, list[dict]] = {}
    seconds = []
    for seed in config.seeds:
        made = {}
        for name, m in priors.items():
            started = time.perf_counter()
            made[prior_row(name)] = futures(config, room, [m], single, seed)
            seconds.append(time.perf_counter() - started)
            made[prior_row(name, tuned=True)] = futures(config, room, [m], single, seed, **tuned[name][0])
        made[CROSS] = futures(config, room, bff, fold, seed)
        made[CROSS_TUNED] = futures(config, room, bff, fold, seed, **tuned[first][0])
        made[WEIGHTED] = futures(config, room, bff, fold, seed, confidence_half=config.confidence_half)
        made[FF] = futures(config, room, ff, fold, seed)
        for name, pred in made.items():
            methods.setdefault(name, []).append(summary(displacement_errors(pred, c.truth), c.valid, horizons))
        print(f"predict_thor3: seed {seed} done", flush=True)
    cv = constant_velocity(c.start, c.speed, c.heading, c.truth.shape[1], config.dt)
    methods = {CV: [summary(displacement_errors(cv, c.truth), c.valid, horizons)]} | methods
    peer = {}
    if config.peer is not None:
        exports = write_exports(config, room, priors[first], bff, root)
        maps = {
            PEER_OWN: Path(str(config.shared)) / PEER_MAP,
            PEER_CROSS: exports["cross"],
            PEER_PRIOR: exports["prior"],
        }
        for name in (PEER_OWN, PEER_CROSS, PEER_PRIOR, PEER_CV):
            record = peer_errors(config, room, root.path, name, maps.get(name), fold)
            e, reached = peer_as_errors(record, c)
            methods[name] = [summary(e, c.valid & reached, horizons)]
            peer[name] = {"wall_s": record["wall_s"], "skipped": record["skipped"], "predicted": len(record["persons"])}
    record = table_record(config, methods, horizons) | {
        "tuned": {name: {"step": step, "costs": costs} for name, (step, costs) in tuned.items()},
        "rollout_seconds": {"median": float(np.median(seconds)), "all": seconds},
        "peer": peer,
        "people": len(c),
        "left_out": c.skipped,
    }
    root.write_json(root.path / "table.json", record)
    root.write_text(root.path / "table.md", table_text(record))
    plots.save_figure(figure(config, room, priors[first], tuned[first][0]), root.path / "futures.png")
    print(table_text(record))
    return record


def prior_row(name: str, tuned: bool = False) -> str:
    step = "step chosen on other scenes" if tuned else "published step"
    return f"BFF prior {name.removeprefix('pretrained:')}, nobody observed, {step}"


def write_exports(config: Config, room: Room, prior: Map, bff: list[Map], root: RunDir) -> dict:
    """The prior's and each fold's cross-fitted BFF map as CLiFF-LHMP CSVs (`bff export`'s defaults)."""
    folder = root.path / "exports"
    folder.mkdir(parents=True, exist_ok=True)

    def export(m: Map, name: str) -> Path:
        cliff = cliff_from_probabilities(m.probabilities, room.grid, evidence=m.concentration)
        return write_cliff_csv(cliff, folder / name)

    return {"prior": export(prior, "prior.csv"), "cross": [export(m, f"cross_{f}.csv") for f, m in enumerate(bff)]}


def table_record(config: Config, methods: dict[str, list[dict]], horizons: dict[float, int]) -> dict:
    """Per method and horizon: the matched pairs, mean ADE/FDE (mean over samples) and their spread over seeds;
    paired intervals of the prior against constant velocity and of the cross-fitted BFF against the client."""
    matched = {h: np.all([np.isfinite(r[0][h]["ade_mean"]) for r in methods.values()], axis=0) for h in horizons}
    rows: dict = {}
    for name, runs in methods.items():
        rows[name] = {}
        for h in horizons:
            m = matched[h]
            values = {k: [float(np.mean(r[h][k][m])) for r in runs] for k in ("ade_mean", "fde_mean", "ade_best")}
            rows[name][f"{h:g}"] = {k: float(np.mean(v)) for k, v in values.items()} | {
                "ade_sd": float(np.std(values["ade_mean"])),
                "pairs": int(m.sum()),
            }
    rng = np.random.default_rng(0)
    intervals = {}
    first = config.priors[0]
    pairs = [(prior_row(first), CV), (prior_row(first, tuned=True), CV), (CROSS, PEER_OWN), (CROSS_TUNED, PEER_OWN)]
    for a, b in [*pairs, (PEER_CROSS, PEER_OWN)]:
        if a in methods and b in methods:
            for h in horizons:
                m = matched[h]
                mean_a = np.mean([r[h]["ade_mean"] for r in methods[a]], 0)
                mean_b = np.mean([r[h]["ade_mean"] for r in methods[b]], 0)
                intervals[f"{a} - {b} @ {h:g}"] = paired_interval(
                    np.where(m, mean_a, np.nan), np.where(m, mean_b, np.nan), rng
                )
    return {
        "settings": dataclasses.asdict(config),
        "horizons": [f"{h:g}" for h in horizons],
        "rows": rows,
        "intervals": intervals,
    }


def table_text(record: dict) -> str:
    hs = record["horizons"]
    lines = ["| method | " + " | ".join(f"{h} s" for h in hs) + " |", "|---|" + "---|" * len(hs)]
    for name, row in record["rows"].items():
        cells = []
        for h in hs:
            r = row[h]
            spread = f" ± {r['ade_sd']:.2f}" if r["ade_sd"] > 0 else ""
            cells.append(f"{r['ade_mean']:.2f}{spread} / {r['fde_mean']:.2f}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    pairs = ", ".join(f"{h} s: {record['rows'][CV][h]['pairs']}" for h in hs)
    lines.append(
        f"\nMean ADE / FDE (m) over the samples, ± the spread (sd) over sampling seeds; matched people: {pairs}.\n"
    )
    lines.append("| paired difference of mean ADE (m) | mean | 95 % interval | people |\n|---|---|---|---|")
    for name, i in record["intervals"].items():
        lines.append(f"| {name} s | {i['mean']:+.3f} | {i['low']:+.3f} to {i['high']:+.3f} | {i['pairs']} |")
    return "\n".join(lines) + "\n"


def figure(config: Config, room: Room, prior: Map, step: dict):
    """Six people's futures from the prior with the chosen step (nobody of the room observed)."""
    c = room.cases
    pred = futures(config, room, [prior], np.zeros(len(c), int), config.seeds[0], **step)
    shown = np.argsort(-c.valid.sum(1), kind="stable")[:6]
    observed = np.concatenate([c.observed, c.start[:, None]], axis=1)
    truth = np.concatenate([c.start[:, None], c.truth], axis=1)
    titles = [f"person {c.person_id[i]}: BFF prior, nobody observed" for i in shown]
    return plots.futures_figure(room.occupancy, observed[shown], truth[shown], pred[shown], titles)
