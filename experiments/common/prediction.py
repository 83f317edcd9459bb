"""What the prediction experiments share: maps of a scene, futures over them, the published client, the tables."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import time
from pathlib import Path
from typing import Literal

import jax
import numpy as np

from bff_jax import plots
from bff_jax._files import read_json
from bff_jax._system import check_memory
from bff_jax.cliff_maps import CliffMap, cliff_from_probabilities, cliff_to_grid
from bff_jax.defaults import DEFAULT_MIN_SPEED
from bff_jax.errors import ConfigError, InputError
from bff_jax.floor_field import floor_field, transition_counts
from bff_jax.grid import Grid
from bff_jax.io.cliff import read_cliff, write_cliff_csv
from bff_jax.io.maps import OccupancyMap
from bff_jax.io.tracks import Tracks
from bff_jax.posterior import posterior
from bff_jax.predict.rollout import (
    MAX_REACH,
    Choose,
    CliffMotionMap,
    MotionMap,
    Unmapped,
    Walls,
    Within,
    cliff_motion_map,
    concentration_confidence,
    motion_map,
    rollout,
)
from bff_jax.predict.scores import Cases, horizon_errors, paired_interval
from bff_jax.prior.prior_maps import prior_map_from_checkpoint
from experiments.common.rundir import RunDir, run_dir

CV = "constant velocity"
Lookup = Literal["cells", "locations"]


@dataclasses.dataclass(frozen=True)
class Room:
    """A scene: its map and what its unknown space is, the people to predict and the 1 m grid of the maps."""

    name: str
    occupancy: OccupancyMap
    unknown: float
    cases: Cases
    grid: Grid


@dataclasses.dataclass(frozen=True)
class Map:
    """A map: (rows, cols, k) probabilities (zero where no model) and (rows, cols) concentration N + alpha, on
    `grid` (None: the room's); `cliff`: the CLiFF-map it was binned from, if it was (stepped on as it is by
    `Step(lookup="locations")`)."""

    probabilities: np.ndarray
    concentration: np.ndarray
    grid: Grid | None = None
    cliff: CliffMap | None = None

    def only(self, cells: np.ndarray) -> Map:
        """The map with no model outside `cells`, a (rows, cols) mask (e.g. where people were seen)."""
        return dataclasses.replace(self, probabilities=np.where(cells[..., None], self.probabilities, 0.0), cliff=None)


@dataclasses.dataclass(frozen=True)
class Step:
    """The rollout's settings: futures per person, seconds a step, the turning kernel, the sharpening, the
    concentration that gets weight 1/2 against the heading (None: weight 1, the published step), how a heading
    is drawn within a bin, what a step into a wall does and whether a future ends where the map has no model
    (`bff_jax.predict.rollout`); `lookup`: "cells", a step draws from the cell under it (`motion_map`), or
    "locations", the client's step (`cliff_motion_map`: the map's own CLiFF locations, or a grid map exported as
    `bff export` does) with its `radius` (metres) and `choose` rule."""

    samples: int
    dt: float
    beta: float = 1.0
    sharpen: float = 1.0
    confidence_half: float | None = None
    within: Within = "uniform"
    walls: Walls = "resample"
    unmapped: Unmapped = "walk"
    lookup: Lookup = "cells"
    radius: float = 1.0
    choose: Choose = "observed"

    def __post_init__(self):
        if self.lookup not in ("cells", "locations"):
            raise ConfigError(f"lookup: cells or locations, got {self.lookup!r}")
        if self.lookup == "locations" and self.confidence_half is not None:
            raise ConfigError("confidence_half: the client's step (lookup locations) has no per-cell confidence")


def map_grid(occupancy: OccupancyMap) -> Grid:
    """The 1 m grid over the map, from its lower-left corner (as `bff prior` makes it)."""
    x0, x1, y0, y1 = occupancy.grid.extent
    return Grid.covering(x0, y0, x1, y1, 1.0)


def prior_map(room: Room, name: str, alpha: float) -> Map:
    """The prior set's map of the room (at the set's best resolution), no model where not computed."""
    run = run_dir(name, "priors")
    resolution = run.best_resolution()
    pm = prior_map_from_checkpoint(
        run.prior_dir(resolution), room.occupancy, room.grid, resolution, unknown=room.unknown, progress=False
    )
    p = np.where(pm.computed[..., None], pm.prior, 0.0).astype(np.float32)
    return Map(p, np.full(room.grid.shape, alpha))


def maps_from(tracks: Tracks, grid: Grid, prior: Map, alpha: float) -> tuple[Map, Map]:
    """(BFF posterior, floor field) from the tracks' moving rows: a cell with neither a prior nor an
    observation has no model, and the floor field none where nobody was seen."""
    moving = tracks.velocity >= DEFAULT_MIN_SPEED
    counts = np.asarray(transition_counts(grid, tracks.x[moving], tracks.y[moving], tracks.motion_angle[moving], 8))
    n = counts.sum(-1)
    modelled = prior.probabilities.sum(-1) > 0
    post = np.asarray(posterior(np.where(modelled[..., None], prior.probabilities, 1 / 8), counts, alpha))
    bff = Map(np.where((modelled | (n > 0))[..., None], post, 0.0), n + alpha)
    ff = Map(np.where((n > 0)[..., None], np.asarray(floor_field(counts)), 0.0), n.astype(np.float64))
    return bff, ff


def cliff_map(path: Path, grid: Grid) -> Map:
    """A CLiFF-map file on `grid` (`cliff_to_grid`: each cell its nearest location, none where none is near)."""
    cliff = read_cliff(path)
    return Map(cliff_to_grid(cliff, grid), np.ones(grid.shape), grid, cliff)


def futures(room: Room, maps: list[Map], fold: np.ndarray, seed: int, step: Step) -> np.ndarray:
    """(people, samples, steps, 2): each fold's people rolled out over their fold's map (`maps[fold]`)."""
    c = room.cases
    steps = c.truth.shape[1]
    out = np.zeros((len(c), step.samples, steps, 2), np.float32)
    for f in np.unique(fold):
        m = maps[f]
        half = step.confidence_half
        confidence = None if half is None else concentration_confidence(m.concentration, half)
        grid = room.grid if m.grid is None else m.grid
        mod: MotionMap | CliffMotionMap
        if step.lookup == "locations":
            cliff = m.cliff or cliff_from_probabilities(m.probabilities, grid, evidence=m.concentration)
            mod = cliff_motion_map(cliff, step.radius, room.occupancy, room.unknown, step.choose, step.sharpen)
        else:
            mod = motion_map(m.probabilities, grid, room.occupancy, room.unknown, confidence, step.sharpen)
        sel = fold == f
        pred = rollout(
            jax.random.key(seed),
            mod,
            c.person_id[sel],
            c.start[sel],
            c.speed[sel],
            c.heading[sel],
            steps=steps,
            samples=step.samples,
            dt=step.dt,
            beta=step.beta,
            within=step.within,
            walls=step.walls,
            unmapped=step.unmapped,
        )
        out[sel] = np.asarray(pred)
    return out


def summary(errors: np.ndarray, valid: np.ndarray, horizons: dict[float, int]) -> dict[float, dict]:
    """horizon -> `horizon_errors` there: (people,) ADE and FDE, mean over the samples still running and best
    of them (NaN where the truth does not reach the horizon, or every sample ended: the client's stop).

    Args:
      errors: (people, samples, steps); valid: (people, steps) where the truth exists.
    """
    return {h: horizon_errors(errors, valid, n) for h, n in horizons.items()}


def cost(rows: dict[float, dict], on: tuple[float, ...]) -> float:
    """Mean over the horizons `on` (those the `summary` has; all of its own where none) of the mean ADE of the
    people whose truth reaches each."""
    horizons = [h for h in on if h in rows] or list(rows)
    return float(np.mean([np.nanmean(rows[h]["ade_mean"]) for h in horizons]))


@dataclasses.dataclass(frozen=True)
class Peer:
    """The published client (`run_cliff_lhmp.py` in `folder`), run by `python` (a throwaway environment) over
    `data` (its track CSV) with the given settings."""

    folder: str
    python: str
    data: Path
    observe: int
    horizon: float
    beta: float
    radius: float
    dt: float

    def errors(self, cases: Cases, workdir: Path, tag: str, maps: list[Path] | Path | None, fold) -> dict:
        """The client's errors JSON, with its wall time: a CLiFF-map file for everyone, one per fold
        (`maps[fold]`), or None for its constant velocity."""
        out = workdir / "peer"
        out.mkdir(parents=True, exist_ok=True)
        persons = out / "persons.txt"
        persons.write_text(" ".join(str(p) for p in cases.person_id) + "\n")
        errors = out / f"{tag}_errors.json"
        command = [self.python, str(Path(self.folder) / "run_cliff_lhmp.py"), "--data", str(self.data)]
        command += ["--persons", str(persons), "--out", str(out / f"{tag}_rows.csv"), "--errors", str(errors)]
        command += ["--observe", str(self.observe), "--horizon", f"{self.horizon:g}", "--beta", f"{self.beta:g}"]
        command += ["--radius", f"{self.radius:g}", "--dt", f"{self.dt:g}"]
        if maps is None:
            command += ["--method", "cvm"]
        elif isinstance(maps, list):
            per_person = {str(p): str(maps[f]) for p, f in zip(cases.person_id, fold)}
            (out / f"{tag}_maps.json").write_text(json.dumps(per_person))
            command += ["--method", "mod", "--mod-per-person", str(out / f"{tag}_maps.json")]
        else:
            command += ["--method", "mod", "--mod", str(maps)]
        started = time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            raise ConfigError(f"the peer client failed ({' '.join(command)}): {done.stderr.strip()[-500:]}")
        if not errors.is_file():
            raise ConfigError(
                f"peer: {self.folder}: its client ended well but wrote no {errors} (not the published one?)"
            )
        record = read_json(errors, "the peer client's errors")
        if not isinstance(record, dict) or not isinstance(record.get("persons"), dict):
            raise ConfigError(f"peer: {errors}: no errors per person (a JSON object with persons)")
        record["wall_s"] = time.perf_counter() - started
        return record


def probe_peer(folder: str, python: str) -> None:
    """ConfigError, before any work, unless `python` runs the client's runner in `folder` and it takes the
    options this code gives it (its --help names them)."""
    runner = Path(folder) / "run_cliff_lhmp.py"
    try:
        done = subprocess.run([python, str(runner), "--help"], capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise ConfigError(f"peer_python: {python} cannot run {runner}: {err}") from None
    wanted = ("--data", "--persons", "--errors", "--method", "--mod")
    if done.returncode != 0 or not all(option in done.stdout for option in wanted):
        why = done.stderr.strip()[-300:] or "its --help does not name " + ", ".join(wanted)
        raise ConfigError(f"peer: {python} {runner} --help: not the published client's runner ({why})")


def check_prediction(config) -> None:
    """ConfigError, before any work, for a prediction experiment's setting no run can use: the shared
    counts, steps and spreads of predict_atc and predict_thor3, and prior sets that cannot be found."""
    for name in ("observe", "samples"):
        if getattr(config, name) < 1:
            raise ConfigError(f"{name}: at least 1, got {getattr(config, name)}")
    for name in ("horizon", "dt", "alpha", "radius", "confidence_half"):
        if hasattr(config, name) and not 0 < getattr(config, name) < math.inf:
            raise ConfigError(f"{name}: must be a positive number, got {getattr(config, name)}")
    if not config.radius < MAX_REACH**2:
        raise ConfigError(
            f"radius: the client's squared distance (m^2), below {MAX_REACH**2:.0e} (a reach of {MAX_REACH:.0e} m), "
            f"got {config.radius:g}"
        )
    if not all(isinstance(s, int) and 0 <= s < 2**63 for s in config.seeds):
        raise ConfigError(f"seeds: sampling seeds are whole numbers from 0 to 2^63 - 1, got {config.seeds!r:.80}")
    for name in ("seeds", "priors"):
        values = getattr(config, name)
        if len(set(values)) < len(values):
            twice = sorted({str(v) for v in values if values.count(v) > 1})
            raise ConfigError(f"{name}: {', '.join(twice)} given more than once (each run or row once)")
    if not 0 <= config.beta < math.inf:
        raise ConfigError(f"beta: a number >= 0, got {config.beta}")
    if not config.beta_grid or not all(0 <= b < math.inf for b in config.beta_grid):
        raise ConfigError(f"beta_grid: one or more numbers >= 0, got {config.beta_grid}")
    if not config.sharpen_grid or not all(0 < v < 100 for v in config.sharpen_grid):
        raise ConfigError(f"sharpen_grid: one or more numbers in (0, 100), got {config.sharpen_grid}")
    folders: dict = {}
    for name in config.priors:
        source = run_dir(name, "priors")
        if not source.has_trained_priors():
            raise ConfigError(f"priors: {name} holds no trained priors (settings.json and priors/<res>/)")
        if (same := folders.setdefault(source.path.resolve(), name)) != name:
            raise ConfigError(f"priors: {same} and {name} are one run folder ({source.path.resolve()})")


FUTURE_BYTES = 64  # memory per point of a future: the rollout's float32, its float64 copy and the errors


def check_room(config, room: Room) -> None:
    """ConfigError, before its futures are sampled, where a room's people, samples and steps would not fit in
    memory."""
    people, steps = len(room.cases), room.cases.truth.shape[1]
    try:
        check_memory(
            FUTURE_BYTES * people * config.samples * steps,
            f"{room.name}: {people:,} people x {config.samples:,} samples x {steps:,} steps",
            "fewer samples or a shorter horizon",
        )
    except InputError as err:
        raise ConfigError(f"samples, horizon: {err}") from None


def check_peer(folder: str, python: str) -> None:
    """ConfigError, before any work, unless `folder` holds the client's runner and `python` is a program."""
    runner = Path(folder) / "run_cliff_lhmp.py"
    if not runner.is_file():
        raise ConfigError(f"peer: {folder} holds no run_cliff_lhmp.py (the folder ../shared/peers)")
    if not (Path(python).is_file() and os.access(python, os.X_OK)):
        raise ConfigError(f"peer_python: {python} is not a program (a Python with numpy<2, pandas and scipy)")


def peer_as_errors(record: dict, cases: Cases) -> np.ndarray:
    """(people, samples, steps) the client's errors, NaN where a sample stopped or a person was not predicted."""
    steps = cases.truth.shape[1]
    samples = max((len(v["errors"]) for v in record["persons"].values()), default=1)
    e = np.full((len(cases), samples, steps), np.nan)
    for i, pid in enumerate(cases.person_id):
        for s, row in enumerate(record["persons"].get(str(pid), {"errors": []})["errors"]):
            e[i, s, : min(len(row), steps)] = row[:steps]
    return e


def export(m: Map, grid: Grid, path: Path, cells=None) -> Path:
    """A map as the client's CSV, as `bff export` writes it: cells with a model (of `cells`, a (rows, cols) mask,
    where given), observation_ratio from N + alpha."""
    cliff = cliff_from_probabilities(m.probabilities, grid, evidence=m.concentration, cells=cells)
    return write_cliff_csv(cliff, path)


def table_record(methods: dict[str, list[dict]], horizons: dict[float, int], pairs: list[tuple[str, str]]) -> dict:
    """Per method and horizon: mean ADE/FDE over the people every method has there in every run (the matched
    set), their spread over runs (seeds), and paired intervals of mean ADE for `pairs` (a, b) of methods, each
    over the people both of its methods have (a future that ended elsewhere does not shrink it)."""

    def has(names) -> dict:
        return {h: np.all([~np.isnan(r[h]["ade_mean"]) for n in names for r in methods[n]], axis=0) for h in horizons}

    matched = has(methods)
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
    for a, b in pairs:
        if a in methods and b in methods:
            both = has((a, b))
            for h in horizons:
                m = both[h]
                mean_a = np.mean([r[h]["ade_mean"] for r in methods[a]], 0)
                mean_b = np.mean([r[h]["ade_mean"] for r in methods[b]], 0)
                intervals[f"{a} - {b} @ {h:g}"] = paired_interval(
                    np.where(m, mean_a, np.nan), np.where(m, mean_b, np.nan), rng
                )
    return {"horizons": [f"{h:g}" for h in horizons], "rows": rows, "intervals": intervals}


def table_text(record: dict) -> str:
    """The table and the intervals in Markdown."""
    hs = record["horizons"]
    lines = ["| method | " + " | ".join(f"{h} s" for h in hs) + " |", "|---|" + "---|" * len(hs)]
    for name, row in record["rows"].items():
        cells = []
        for h in hs:
            r = row[h]
            spread = f" ± {r['ade_sd']:.2f}" if r["ade_sd"] > 0 else ""
            cells.append(f"{r['ade_mean']:.2f}{spread} / {r['fde_mean']:.2f}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    first = next(iter(record["rows"].values()))
    pairs = ", ".join(f"{h} s: {first[h]['pairs']}" for h in hs)
    lines.append(
        f"\nMean ADE / FDE (m), mean over each person's samples, ± the spread (sd) of the ADE over sampling "
        f"seeds; the same people for every method (matched), per horizon: {pairs}.\n"
    )
    lines.append("| paired difference of mean ADE (m) | mean | 95 % interval | people |\n|---|---|---|---|")
    for name, i in record["intervals"].items():
        lines.append(f"| {name} s | {i['mean']:+.3f} | {i['low']:+.3f} to {i['high']:+.3f} | {i['pairs']} |")
    return "\n".join(lines) + "\n"


def figure(room: Room, pred: np.ndarray, title: str, people: int = 6):
    """`people` of the room's people with the longest truth: observed, truth and `pred` futures."""
    c = room.cases
    shown = np.argsort(-c.valid.sum(1), kind="stable")[:people]
    observed = np.concatenate([c.observed, c.start[:, None]], axis=1)
    truth = np.concatenate([c.start[:, None], c.truth], axis=1)
    titles = [f"person {c.person_id[i]}: {title}" for i in shown]
    return plots.futures_figure(room.occupancy, observed[shown], truth[shown], pred[shown], titles)


def prior_futures(room: Room, priors: dict[str, Map], tuned: dict[str, Step], seed: int, published: Step, row):
    """({row(name, tuned): futures} of every prior with the published step and with its tuned one, the seconds
    each published rollout took); `row(name, tuned: bool)` names the rows."""
    single = np.zeros(len(room.cases), int)
    made, seconds = {}, []
    for name, m in priors.items():
        started = time.perf_counter()
        made[row(name, False)] = futures(room, [m], single, seed, published)
        seconds.append(time.perf_counter() - started)
        made[row(name, True)] = futures(room, [m], single, seed, tuned[name])
    return made, seconds


def write_results(root: RunDir, methods: dict[str, list[dict]], horizons, pairs, extra: dict, shown, title: str):
    """table.json (`table_record` with `extra`), table.md, and futures.png of `shown` (a room's futures)."""
    room, pred = shown
    record = (
        table_record(methods, horizons, pairs) | extra | {"people": len(room.cases), "left_out": room.cases.skipped}
    )
    root.write_json(root.path / "table.json", record)
    root.write_text(root.path / "table.md", table_text(record))
    plots.save_figure(figure(room, pred, title), root.path / "futures.png")
    print(table_text(record))
    return record
