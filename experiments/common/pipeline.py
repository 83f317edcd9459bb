"""The paper's experiments as steps: load an environment, train priors, map them, score curves, write results."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import subprocess
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from bff_jax import plots
from bff_jax._checks import check_k
from bff_jax._files import atomic_path
from bff_jax.alpha import fit_alpha
from bff_jax.cliff_maps import CliffMap, cliff_to_grid, default_radius, no_cell_modelled, observation_likelihood
from bff_jax.effective_counts import effective_counts, people_per_cell
from bff_jax.errors import ConfigError, InputError
from bff_jax.floor_field import floor_field, transition_counts
from bff_jax.grid import Grid
from bff_jax.heldout import FF_EB, FF_ONE, HeldoutCurves, bff_name, heldout_curves, split_people
from bff_jax.heldout import UNIFORM as UNIFORM_CURVE
from bff_jax.io import datasets
from bff_jax.io.cliff import read_cliff
from bff_jax.io.maps import OccupancyMap
from bff_jax.io.tracks import Tracks
from bff_jax.likelihood import (
    FF,
    FITTED_ALPHAS,
    UNIFORM,
    Curves,
    likelihood_curves,
    likelihood_report,
    percent_of_range,
    sample_sizes,
)
from bff_jax.parallel import data_mesh
from bff_jax.posterior import posterior
from bff_jax.prior.nets import NetConfig
from bff_jax.prior.prior_maps import PriorMap, prior_map_from_checkpoint
from bff_jax.prior.train import fit
from bff_jax.prior.windows import check_window_memory, training_pairs, window_scales
from bff_jax.scores import score_report
from bff_jax.tables import markdown_table
from experiments.common.rundir import RunDir, run_dir
from experiments.common.settings import S, Settings

PAPER_TABLE_I = {
    "ATC-S": {"uniform": 0.125, "0.4 m": 0.206, "0.8 m": 0.184, "1 m": 0.189, "upper bound": 0.236},
    "KTH": {"uniform": 0.125, "0.4 m": 0.126, "0.8 m": 0.138, "1 m": 0.151, "upper bound": 0.193},
}
FIG4_SIDE_M = 12.0


@dataclasses.dataclass(frozen=True)
class NamedPrior:
    """A prior that no network made (e.g. a floor field used as prior), beside `PriorMap`s in the curves.

    Attributes:
      prior: (rows, cols, k) rows summing to 1.
      source: provenance recorded in the curves file.
    """

    prior: np.ndarray
    source: dict


Prior = PriorMap | NamedPrior


@dataclasses.dataclass(frozen=True)
class Environment:
    """One evaluation environment.

    Attributes:
      name: "ATC-S" or "KTH" (the paper's names).
      label: what it is here, for figures.
      occupancy, grid: the map and the floor-field cells.
      fit: the tracks whose first n observations build the models.
      evaluation: the tracks every model is scored on.
    """

    name: str
    label: str
    occupancy: OccupancyMap
    grid: Grid
    fit: Tracks
    evaluation: Tracks


def resolution_label(resolution: float) -> str:
    return f"{resolution:g} m"


def data_source(data_dir: Path) -> dict:
    info = datasets.scenes_info(data_dir)
    if info is None:
        return {"kind": "real", "path": str(data_dir)}
    return {
        "kind": "simulated scenes",
        "path": str(data_dir),
        "seed": info.get("seed"),
        "simulator": info.get("simulator"),
    }


def describe_source(source: dict) -> str:
    if source["kind"] == "real":
        return f"data from {source['path']}"
    return f"embedded simulated scenes ({source['simulator']}, seed {source['seed']}), not the paper's data"


def git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=Path(__file__).parent, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 else "unknown"


def load_atc(data_dir: Path, settings: Settings) -> tuple[Environment, Tracks]:
    """ATC-S as an environment (models from the test or training day), and the training day."""
    occupancy = datasets.load_atc_map(data_dir)
    grid = datasets.floor_field_grid(occupancy, datasets.ATC_GRID_ORIGIN, settings.grid_resolution)
    train_day = datasets.load_atc_day(data_dir, datasets.ATC_TRAIN_DAY, settings.min_speed)
    test_day = datasets.load_atc_day(data_dir, datasets.ATC_TEST_DAY, settings.min_speed)
    fit_tracks = test_day if settings.fit_on == "test" else train_day
    label = "ATC-S (models from " + ("ATC-S itself)" if settings.fit_on == "test" else "the training day ATC-W)")
    return Environment("ATC-S", label, occupancy, grid, fit_tracks, test_day), train_day


def load_kth(data_dir: Path, settings: Settings) -> Environment:
    occupancy = datasets.load_kth_map(data_dir)
    grid = datasets.floor_field_grid(occupancy, datasets.KTH_GRID_ORIGIN, settings.grid_resolution)
    tracks = datasets.load_kth_tracks(data_dir, settings.min_speed)
    return Environment("KTH", "KTH (unseen environment)", occupancy, grid, tracks, tracks)


def counts_of(grid: Grid, tracks: Tracks, k: int) -> np.ndarray:
    return np.asarray(transition_counts(grid, tracks.x, tracks.y, tracks.motion_angle, k))


def train_priors(
    run: RunDir,
    occupancy: OccupancyMap,
    grid: Grid,
    train_day: Tracks,
    val_day: Tracks,
    settings: Settings,
    progress: bool = True,
    unknown: float = 1.0,
) -> dict[float, Path]:
    """One prior network per resolution of the settings, on the floor field of `train_day`, validated on `val_day`.

    Each trains under <run>/priors/<resolution>/ (resumed from its checkpoints
    if there are some) and gets its loss.png when done. Returns resolution -> folder.
    """
    k, w = settings.net.k, settings.net.window
    train_counts, val_counts = counts_of(grid, train_day, k), counts_of(grid, val_day, k)
    mesh = data_mesh() if settings.data_parallel else None
    dirs = run.prior_dirs(settings.resolutions)
    for resolution, folder in dirs.items():
        scale = window_scales(resolution, occupancy.resolution, settings.net.scales)
        m, inputs = settings.min_cell_count, settings.net.inputs
        train_w, train_t, _ = training_pairs(occupancy, grid, train_counts, scale, w, m, unknown, inputs)
        try:
            val_w, val_t, _ = training_pairs(occupancy, grid, val_counts, scale, w, m, unknown, inputs)
        except ValueError as err:
            raise InputError(f"validation tracks: {err}") from None
        targets = {"min_cell_count": m, "train_cells": len(train_t), "val_cells": len(val_t)}
        check_targets(folder, targets | {"train_counts": digest(train_counts), "val_counts": digest(val_counts)})
        desc = f"prior {resolution_label(resolution)}/px"
        result = fit(
            settings.net,
            settings.train,
            (train_w, train_t),
            (val_w, val_t),
            folder,
            progress=progress,
            desc=desc,
            mesh=mesh,
        )
        plots.save_figure(plots.loss_figure(result.history), folder / "loss.png")
    return dirs


def check_networks_fit(settings: Settings, occupancies) -> None:
    """ConfigError, before anything is written, for networks the maps cannot take: a `net.k` out of range, an
    input resolution that is no whole multiple of a map's, or windows that would not fit in memory."""
    try:
        check_k(settings.net.k)
    except InputError as err:
        raise ConfigError(f"net.k: {err}") from None
    for occupancy in occupancies:
        for resolution in settings.resolutions:
            try:
                scales = window_scales(resolution, occupancy.resolution, settings.net.scales)
                for scale in scales if isinstance(scales, tuple) else (scales,):
                    check_window_memory(occupancy, 1, settings.net.window, scale, len(settings.net.inputs))
            except InputError as err:
                raise ConfigError(f"resolutions {resolution:g}, net.window {settings.net.window}: {err}") from None


def given_priors(given: str | None) -> RunDir | None:
    """The run folder of `priors` (a run folder or pretrained:NAME) when set, checked: call it before writing
    anything, so that a refused run leaves its work folder as it was."""
    if given is None:
        return None
    source = run_dir(given, "priors")
    if not source.has_trained_priors():
        raise ConfigError(f"priors: {source.path} holds no trained priors (settings.json and priors/<res>/)")
    return source


def trained_or_given(given: str | None, train, settings: S) -> tuple[dict[float, Path], S]:
    """(resolution -> network folder, the settings with the networks' own): `given`'s trained networks (a run
    folder or pretrained:NAME) when set, else those `train()` trains."""
    source = given_priors(given)
    if source is None:
        return train(), settings
    settings = source.settings_for_priors(settings)
    print(f"priors: {given} ({source.path}), trained with the {settings.preset} preset; not trained again")
    return source.prior_dirs(settings.resolutions), settings


TARGETS_FILE = "targets.json"
# The settings a run's networks learn from beside the network and training ones: a resume must keep them.
TRAINING_FIELDS = ("grid_resolution", "min_cell_count", "min_speed")


def digest(counts) -> str:
    """A short fingerprint of a floor field's counts: other data with the same cells has another."""
    return hashlib.sha256(np.ascontiguousarray(counts, np.int64).tobytes()).hexdigest()[:16]


def check_targets(folder: Path, targets: dict) -> None:
    """Record what a network trains on; refuse to resume one that was trained on other cells or counts (a
    record written before the counts' fingerprints were kept is checked on its cells)."""
    path = folder / TARGETS_FILE
    if path.is_file():
        saved = json.loads(path.read_text())
        differ = [f"{k} {saved.get(k)} vs {v}" for k, v in targets.items() if k in saved and saved[k] != v]
        if differ:
            raise InputError(f"{folder}: its network was trained on other cells or counts ({', '.join(differ)})")
        return
    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(targets))


def map_priors(
    networks: dict[float, Path],
    env: Environment,
    out: RunDir | None,
    k: int,
    expected_net: NetConfig | None = None,
    progress: bool = True,
    unknown: float = 1.0,
    tag: str = "",
) -> dict[str, PriorMap]:
    """Prior maps of the environment for each trained network; npz + PNGs in `out` (None: not written).

    Labels are "<resolution> m" with `tag` appended (e.g. " mall" for priors from another building).
    """
    maps = {}
    for resolution, folder in networks.items():
        label = resolution_label(resolution) + tag
        pm = prior_map_from_checkpoint(
            folder,
            env.occupancy,
            env.grid,
            resolution,
            net=expected_net,
            progress=progress,
            unknown=unknown,
            source={"environment": env.name, "unknown": unknown},
        )
        if pm.prior.shape[-1] != k:
            raise InputError(
                f"{folder}: the network predicts {pm.prior.shape[-1]} directions, the settings ask for {k}"
            )
        maps[label] = pm
        if out is None:
            continue
        pm.save(out.prior_map_file(env.name, resolution, tag))
        title = f"{env.name} prior, {label}/px"
        plots.save_figure(
            plots.directions_figure(pm.prior, env.grid, title),
            out.prior_map_file(env.name, resolution, tag, "_directions.png"),
        )
        fig = plots.map_of_dynamics_figure({title: pm.prior}, env.grid, env.occupancy)
        plots.save_figure(fig, out.prior_map_file(env.name, resolution, tag, "_arrows.png"))
    return maps


def evaluate(env: Environment, priors: Mapping[str, Prior], settings: Settings) -> Curves:
    """The paper's curves on one environment: FF, BFF(uniform), BFF(each prior)."""
    fit_xy = (env.fit.x, env.fit.y, env.fit.motion_angle)
    eval_xy = (env.evaluation.x, env.evaluation.y, env.evaluation.motion_angle)
    return likelihood_curves(
        env.grid,
        fit_xy,
        eval_xy,
        sample_sizes(len(env.fit), settings.chunk, settings.max_n, include_all=True),
        {label: pm.prior for label, pm in priors.items()},
        alpha=settings.alpha,
        missing=settings.missing,
        k=settings.net.k,
        fit_person_id=env.fit.person_id if settings.alpha == "fit-people" else None,
    )


# The held-out curves' alpha rules: the paper's 5 (the default, which wins transfer_table's alpha_rules.md), and
# empirical Bayes on people and the held-out fit beside it.
HELDOUT_RULES: tuple[str | float, ...] = (5.0, "eb-people", "heldout")


def heldout_split(env: Environment) -> tuple[Tracks, Tracks, str]:
    """(pool, evaluation, how): the fit tracks' people alternately, when the environment scores models on the
    tracks they are built from; else the fit tracks as pool and the evaluation tracks as they are."""
    if env.fit is not env.evaluation:
        return env.fit, env.evaluation, f"pool: the models' tracks; evaluation: {env.name}'s"
    pool = split_people(env.fit.person_id, env.fit.time, "alternate")
    return env.fit[pool], env.fit[~pool], "people alternately (in order of first appearance) into pool and evaluation"


def heldout_record(
    env: Environment,
    priors: Mapping[str, Prior],
    settings: Settings,
    fixed: Mapping[str, np.ndarray] | None = None,
    how: str | None = None,
) -> tuple[HeldoutCurves, dict]:
    """The held-out curves of the environment (`bff_jax.heldout`, split by `heldout_split`), and their part of a
    curves record.

    `fixed` adds maps that do not learn from n (label -> (rows, cols, k)
    probabilities, e.g. a CLiFF-map on the grid), scored on the evaluation
    people; `how` describes the split where the caller made it.
    """
    pool, ev, split = heldout_split(env)
    # Person ids tell pool from evaluation people only within one set of tracks (another day may reuse them).
    ids = (ev.person_id,) if how is not None or env.fit is env.evaluation else ()
    how = how or split
    curves = heldout_curves(
        env.grid,
        (pool.x, pool.y, pool.motion_angle, pool.person_id, pool.time),
        (ev.x, ev.y, ev.motion_angle, *ids),
        priors={label: pm.prior for label, pm in priors.items()},
        alphas=HELDOUT_RULES,
        missing=settings.missing,
        k=settings.net.k,
    )
    summary = {label: curves.summary(bff_name(label, HELDOUT_RULES[0])) for label in priors}
    scored = {
        label: score_report(p, env.grid, ev.x, ev.y, ev.motion_angle, settings.missing).to_dict()
        for label, p in (fixed or {}).items()
    }
    part = curves.to_dict() | {"split": how, "rules": [str(r) for r in HELDOUT_RULES], "summary": summary}
    return curves, {"heldout": part | {"fixed_models": scored}}


def heldout_figure(curves: Mapping[str, HeldoutCurves], records: Mapping[str, dict], path: Path) -> Path:
    """The held-out log-score curves, one panel per environment, in the style of Fig. 3 (fixed maps dotted):
    the baselines, every prior at alpha 5, and the first prior with the other alpha rules."""
    titles = [f"{r['label']}\nheld out: {r['heldout']['split']}" for r in records.values()]
    fixed = {
        env: {label: f["log_score"] for label, f in r["heldout"]["fixed_models"].items()} for env, r in records.items()
    }
    priors = list(next(iter(records.values()))["heldout"]["summary"])
    shown = [UNIFORM_CURVE, FF, FF_ONE, FF_EB, *(bff_name(p, HELDOUT_RULES[0]) for p in priors)]
    shown += [bff_name(priors[0], rule) for rule in HELDOUT_RULES[1:]] if priors else []
    return plots.save_figure(plots.heldout_figure(curves, titles, "log", fixed, shown), path)


def curves_record(
    env: Environment, curves: Curves, settings: Settings, source: dict, priors: Mapping[str, Prior]
) -> dict:
    """The documented JSON schema of a curves file."""
    return {
        "schema": "bff_jax.curves/1",
        "environment": env.name,
        "label": env.label,
        "data_source": source,
        "git_commit": git_commit(),
        "settings": settings.to_dict(),
        "priors": {label: pm.source for label, pm in priors.items()},
        "grid": env.grid.to_dict(),
        **curves.to_dict(),
    }


def curves_from_record(record: dict) -> Curves:
    return Curves(
        n=np.asarray(record["n"]),
        values={k: np.asarray(v) for k, v in record["L"].items()},
        upper_bound=record["upper_bound"],
        alpha=record["alpha"],
        missing=record["missing"],
        n_eval=record["n_eval"],
        n_eval_outside=record["n_eval_outside"],
        n_fit=record["n_fit"],
        n_fit_outside=record["n_fit_outside"],
        alphas={k: np.asarray(v) for k, v in record.get("alphas", {}).items()},
    )


def read_cliffs(paths) -> dict[str, tuple[Path, CliffMap]]:
    """File name -> (path, map) of CLiFF-map files, read before any long work; ValueError for two of one name."""
    maps: dict[str, tuple[Path, CliffMap]] = {}
    for path in map(Path, paths):
        if path.name in maps:
            raise InputError(f"cliff: {maps[path.name][0]} and {path} share a name; rename one (rows are named by it)")
        maps[path.name] = (path, read_cliff(path))
    return maps


def cliff_probabilities(cliff: CliffMap, env: Environment, radius: float | None = None) -> np.ndarray:
    """(rows, cols, k) the CLiFF-map on the environment's grid, as `cliff_model` puts it there."""
    radius = default_radius(cliff, env.grid.resolution) if radius is None else radius
    return cliff_to_grid(cliff, env.grid, 8, radius)


def cliff_model(cliff: CliffMap, path: Path, env: Environment, label: str, radius: float | None = None) -> dict:
    """A CLiFF-map on the environment's grid, scored on its evaluation set: a `fixed_models` entry.

    The map does not learn from the n observations: one L, and for each
    curve of `add_reached` the first n at which it is as good.
    """
    radius = default_radius(cliff, env.grid.resolution) if radius is None else radius
    probabilities = cliff_probabilities(cliff, env, radius)
    if not probabilities.any():
        raise InputError(f"cliff: {path}: {no_cell_modelled(cliff, env.grid, radius)}")
    ev = env.evaluation
    report = likelihood_report(probabilities, env.grid, ev.x, ev.y, ev.motion_angle)
    nearest = observation_likelihood(cliff, ev.x, ev.y, ev.motion_angle, 8, radius)
    return {
        "label": label,
        "L": report.value,
        "L_nearest_location_per_observation": nearest.value,
        "n_no_model": report.n_no_model,
        "n_outside": report.n_outside,
        "source": {
            "kind": "cliff-map",
            "file": str(path),
            "locations": cliff.n_locations,
            "components": cliff.n_components,
            "radius_m": radius,
            "cells_with_a_model": int((probabilities.sum(-1) > 0).sum()),
        },
    }


def add_reached(fixed: dict, curves: Curves) -> dict:
    """The fixed model's % at n = 0 and, per curve, the first n whose L is at least its L (None: never)."""
    base = float(curves.values[UNIFORM][0])
    reached = {}
    for name, values in curves.values.items():
        at = np.flatnonzero(np.asarray(values) >= fixed["L"])
        reached[name] = int(curves.n[at[0]]) if at.size else None
    return fixed | {"percent": percent_of_range(fixed["L"], base, curves.upper_bound), "reached_at_n": reached}


def _heldout_cells(record: dict, key: str) -> dict | None:
    """Held-out log score, its % and the smoothed FF's catch-up for one Table I row (None: not held out)."""
    held = record.get("heldout")
    if held is None:
        return None
    if key == "uniform":
        return {"log": held["scores"]["uniform"]["log"][0], "log_percent": 0.0, "catch_up": None}
    if key == "upper bound":
        return {"log": held["upper"]["log"], "log_percent": 100.0, "catch_up": None}
    summary = held["summary"].get(key)
    if summary is None:
        return None
    return {
        "log": summary["log0"],
        "log_percent": summary["log_percent0"],
        "catch_up": summary["ff_smoothed_catches_up"],
    }


def table_one(records: dict[str, dict]) -> tuple[str, dict]:
    """Table I at n = 0 per prior, as Markdown and JSON: the paper's L and % (in-sample, the paper's values
    beside), and where a record has held-out curves, the held-out log score (nats/obs), its % of the way from
    uniform to the evaluation people's own floor field, and the pool people at which the smoothed floor field
    (uniform prior, alpha 1) first matches BFF (alpha 5) ("never" within the pool).

    A record's "paper_counterpart" names the paper's environment to set beside it (default: its own name).
    """
    rows: dict[str, dict] = {}
    paper = {env: record.get("paper_counterpart", env) for env, record in records.items()}
    for env, record in records.items():
        for name, cell in curves_from_record(record).table(0).items():
            if name == FF:
                continue
            key = "uniform" if name == UNIFORM else name.removeprefix("BFF(").removesuffix(")")
            held = _heldout_cells(record, key)
            rows.setdefault(key, {})[env] = (
                cell | {"paper_L": PAPER_TABLE_I.get(paper[env], {}).get(key)} | ({"heldout": held} if held else {})
            )
        for fixed in record.get("fixed_models", {}).values():
            row: dict = {"L": fixed["L"], "percent": fixed["percent"], "paper_L": None}
            fixed_held = record.get("heldout", {}).get("fixed_models", {}).get(fixed["label"])
            if fixed_held is not None:
                log = float(fixed_held["log_score"])
                uniform, upper = record["heldout"]["scores"]["uniform"]["log"][0], record["heldout"]["upper"]["log"]
                # A map that does not learn from n has no catch-up people: the empty cell.
                row["heldout"] = {"log": log, "log_percent": percent_of_range(log, uniform, upper), "catch_up": ""}
            rows.setdefault(fixed["label"], {})[env] = row
    rows = {key: cells for key, cells in rows.items() if key != "upper bound"} | {"upper bound": rows["upper bound"]}
    envs = list(records)
    held_envs = {e for e in envs if "heldout" in records[e]}
    header = ["prior"]
    for e in envs:
        named = "paper" if paper[e] == e else f"paper's {paper[e]}"
        header += [f"{e} L", f"{e} %"] + ([f"{e} {named} L"] if paper[e] in PAPER_TABLE_I else [])
        if e in held_envs:
            header += [f"{e} held-out log, nats/obs", f"{e} log %", f"{e} FF smoothed (α=1) catches up at"]
    body = []
    for key, cells in rows.items():
        line = [key]
        for e in envs:
            c = cells.get(e)
            line += ["", ""] if c is None else [f"{c['L']:.3f}", f"{c['percent']:.1f}"]
            if paper[e] in PAPER_TABLE_I:
                line.append("" if c is None or c["paper_L"] is None else f"{c['paper_L']:.3f}")
            if e in held_envs:
                h = None if c is None else c.get("heldout")
                catch = "" if h is None or key in ("uniform", "upper bound") else h["catch_up"]
                line += ["", "", ""] if h is None else [f"{h['log']:.3f}", f"{h['log_percent']:.1f}"]
                line += [] if h is None else ["never" if catch is None else str(catch)]
        body.append(line)
    return markdown_table(header, body), {"n": 0, "rows": rows}


def write_table(out: RunDir, records: dict[str, dict]) -> str:
    markdown, data = table_one(records)
    md_file, json_file = out.table_files
    out.write_text(md_file, markdown)
    out.write_json(json_file, data)
    return markdown


def busiest_box(env: Environment, side_m: float = FIG4_SIDE_M) -> tuple[float, float, float, float]:
    """The side x side metre box (on cell edges) with the most cells observed in the evaluation set."""
    counts = counts_of(env.grid, env.evaluation, 8).sum(-1)
    cells = max(1, int(round(side_m / env.grid.resolution)))
    rows, cols = counts.shape
    h, w = min(cells, rows), min(cells, cols)
    seen = np.pad(np.cumsum(np.cumsum(counts > 0, 0), 1), ((1, 0), (1, 0)))
    window = seen[h:, w:] - seen[:-h, w:] - seen[h:, :-w] + seen[:-h, :-w]
    r, c = np.unravel_index(np.argmax(window), window.shape)
    ox, oy = env.grid.origin
    res = env.grid.resolution
    return ox + c * res, oy + r * res, ox + (c + w) * res, oy + (r + h) * res


def fig4(env: Environment, label: str, prior: Prior, settings: Settings, path: Path) -> Path:
    """The prior, BFF and FF at n = fig4_n, and the gold standard, as arrows over a 12 m x 12 m area."""
    n = min(settings.fig4_n, len(env.fit))
    k = settings.net.k
    counts_n = counts_of(env.grid, env.fit[:n], k)
    gold = floor_field(counts_of(env.grid, env.evaluation, k))
    # With a fitted alpha, the empirical-Bayes alpha of these n observations, as the curves use at this n.
    data = counts_n
    if settings.alpha == "fit-people":
        people = people_per_cell(env.grid, env.fit.person_id[:n], env.fit.x[:n], env.fit.y[:n])
        data = effective_counts(counts_n, people)
    alpha = settings.alpha if settings.alpha not in FITTED_ALPHAS else fit_alpha(prior.prior, data) if n else 1.0
    bff = posterior(prior.prior, data, alpha)
    panels = {
        f"prior ({label}/px)": prior.prior,
        f"BFF, n = {n:,}, alpha {alpha:.3g}": bff,
        f"FF, n = {n:,}": floor_field(counts_n),
        "gold standard (FF of all data)": gold,
    }
    fig = plots.map_of_dynamics_figure(panels, env.grid, env.occupancy, box=busiest_box(env), title=env.label)
    return plots.save_figure(fig, path)


def fig3(records: dict[str, dict], path: Path, titles: list[str] | None = None) -> Path:
    """Fig. 3: one panel per record; a people axis on top where the record counts them ("people"), and the
    maps that do not learn from n (`fixed_models`, e.g. CLiFF-maps) as dotted lines."""
    curves = {env: curves_from_record(r) for env, r in records.items()}
    people = {env: np.asarray(r["people"]) for env, r in records.items() if "people" in r}
    fixed = {env: {f["label"]: f["L"] for f in r.get("fixed_models", {}).values()} for env, r in records.items()}
    titles = titles or [r["label"] for r in records.values()]
    return plots.save_figure(plots.curves_figure(curves, titles, people, fixed), path)


def best_prior(curves: Curves) -> str:
    """The prior label with the highest L at n = 0."""
    priors = {k: v for k, v in curves.values.items() if k not in (FF, UNIFORM)}
    name = max(priors, key=lambda k: priors[k][0])
    return name.removeprefix("BFF(").removesuffix(")")


def summary(title: str, settings: Settings, source: dict, table_md: str, out: RunDir, files: list[Path]) -> str:
    """What a run prints at the end: the data, the settings, Table I and the files written."""
    names = sorted({str(f.relative_to(out.path)) if f.is_relative_to(out.path) else str(f) for f in files})
    lines = [
        f"== {title} ==",
        f"data: {describe_source(source)}; preset {settings.preset}, alpha {settings.alpha}, "
        f"network window {settings.net.window}, {settings.train.epochs} epochs",
        "",
        table_md.rstrip(),
        "",
        f"results in {out.path}/: " + ", ".join(names),
    ]
    return "\n".join(lines)
