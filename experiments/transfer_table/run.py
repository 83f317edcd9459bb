"""One transfer table on buildings no network saw: prior sets against uniform and FF, at n = 0 and over 50 trajectories.

Scenes: the simulated library, the real THÖR3 room, the ETH scenes eth and
hotel, the real ATC afternoon hours (for sets that never saw ATC) and the
corpus' test buildings. Each scene's tracks are taken person after person
(whole trajectories, in order of first appearance); the models after each of
the first 50 trajectories use alpha fitted on effective counts
("fit-people"), and beside them alpha fitted on the raw counts ("fit", which
the paper's average likelihood favours: see the README). A set's resolution is the one with the lowest validation loss
in its own run, so no test scene chooses anything. Trained rows with several
runs (seeds) give the mean and the spread (min .. max).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from bff_jax.errors import ConfigError
from bff_jax.io import atc_hourly, corpus, datasets
from bff_jax.likelihood import FF, UNIFORM, Alpha, likelihood_curves, percent_of_range
from bff_jax.trajectories import by_person_order, trajectory_ends
from experiments.common import pipeline
from experiments.common import scenes as real
from experiments.common.rundir import RunDir, run_dir
from experiments.common.settings import Settings, preset
from experiments.transfer_table.config import Config

TRAJECTORIES = 50
ALPHA: Alpha = "fit-people"
RAW_ALPHA: Alpha = "fit"
ATC_SCENE = "ATC 15-20 h"


@dataclasses.dataclass(frozen=True)
class Scene:
    name: str
    env: pipeline.Environment
    unknown: float


def scenes(shared: Path | None, corpus_dir: Path | None, settings) -> list[Scene]:
    """The scenes that are there: the embedded library always, real ones from `shared`, corpus test buildings."""
    out = [Scene("sim library", pipeline.load_kth(datasets.default_data_dir(), settings), 1.0)]
    if shared is not None:
        missing = [d for d in (real.THOR_DIR, real.EWAP_DIR, real.ATC_DIR) if not (shared / d).is_dir()]
        if missing:
            print(f"transfer_table: {shared} has no {', '.join(missing)}/: those scenes are left out", flush=True)
        if not {real.THOR_DIR, real.EWAP_DIR} & set(missing):
            out += [Scene(n, env, u) for n, (env, u) in real.unseen_real_scenes(shared, settings).items()]
        atc_dir = shared / real.ATC_DIR
        if atc_dir.is_dir():
            occupancy = atc_hourly.load_map(atc_dir)
            grid = datasets.floor_field_grid(occupancy, datasets.ATC_GRID_ORIGIN)
            test = atc_hourly.load_hours(atc_dir, atc_hourly.parse_hours("15-20"), atc_hourly.PARTS).tracks
            out.append(Scene(ATC_SCENE, pipeline.Environment("atc", ATC_SCENE, occupancy, grid, test, test), 1.0))
    if corpus_dir is not None:
        for b in corpus.load_corpus(corpus_dir, roles=("test",)):
            t = b.tracks()
            env = pipeline.Environment(b.name, f"{b.name} (corpus test building)", b.occupancy, b.grid, t, t)
            out.append(Scene(b.name, env, 1.0))
    return [dataclasses.replace(s, env=_whole_trajectories(s.env)) for s in out]


def _whole_trajectories(env: pipeline.Environment) -> pipeline.Environment:
    t = env.evaluation
    t = t[by_person_order(t.person_id, t.time)]
    return dataclasses.replace(env, fit=t, evaluation=t)


def chosen_resolution(run: RunDir) -> float:
    """The run's resolution whose network reached the lowest validation loss."""
    best = {}
    for resolution, folder in run.prior_dirs().items():
        history = json.loads((folder / "history.json").read_text())
        best[resolution] = min(h["val_loss"] for h in history)
    return min(best, key=lambda r: best[r])


def saw_atc(run: RunDir) -> bool:
    """Whether the run's networks were trained on (real) ATC data."""
    source = run.settings().get("data_source", {})
    return "atc" in source or "ATC" in str(source.get("dataset", ""))


def scene_scores(scene: Scene, priors: Mapping[str, np.ndarray]) -> dict[str, dict]:
    """Per prior (and "uniform"): L and % at n = 0, and the mean L over the models after each of the first 50
    trajectories, BFF's and FF's, with alpha `ALPHA` and ("_raw") `RAW_ALPHA`."""
    env = scene.env
    ends = trajectory_ends(env.fit.person_id)[:TRAJECTORIES]
    sizes = np.concatenate([[0], ends])
    fit = (env.fit.x, env.fit.y, env.fit.motion_angle)
    curves, raw = (
        likelihood_curves(env.grid, fit, fit, sizes, priors, alpha=a, fit_person_id=env.fit.person_id)
        for a in (ALPHA, RAW_ALPHA)
    )
    uniform = float(curves.values[UNIFORM][0])
    out = {}
    for name in ["uniform", *priors]:
        key = UNIFORM if name == "uniform" else f"BFF({name})"
        values = curves.values[key]
        out[name] = {
            "L0": float(values[0]),
            "percent0": percent_of_range(float(values[0]), uniform, curves.upper_bound),
            "mean_L_50": float(np.mean(values[1:])),
            "mean_L_50_raw": float(np.mean(raw.values[key][1:])),
            "mean_L_50_ff": float(np.mean(curves.values[FF][1:])),
            "trajectories": int(ends.size),
            "observations_50": int(sizes[-1]),
            "upper_bound": curves.upper_bound,
        }
    return out


def parse_rows(texts: tuple[str, ...]) -> dict[str, list[str]]:
    """name -> runs of each `NAME=RUN[+RUN...]`; ConfigError for a malformed one or the name 'uniform'."""
    rows = {}
    for text in texts:
        name, sep, runs = text.partition("=")
        if not sep or not name.strip() or not runs.strip():
            raise ConfigError(f"rows: expected NAME=RUN[+RUN...], got {text!r}")
        if name.strip() == "uniform":
            raise ConfigError("rows: 'uniform' is the table's own row; name yours otherwise")
        rows[name.strip()] = [r for r in runs.split("+") if r]
    return rows


def run(config: Config, workdir: Path) -> dict:
    """Score every row's runs on every scene and write table_transfer.md and .json under `workdir`; the record."""
    rows = parse_rows(config.rows)
    settings: Settings = preset("cpu")
    shared = Path(config.shared) if config.shared else None
    corpus_dir = Path(config.corpus) if config.corpus else corpus.default_corpus_dir()
    table_scenes = scenes(shared, corpus_dir, settings)
    runs: dict[str, list[tuple[RunDir, float]]] = {}
    record: dict = {
        "alpha": ALPHA,
        "raw_alpha": RAW_ALPHA,
        "trajectories": TRAJECTORIES,
        "scenes": [s.name for s in table_scenes],
        "rows": {"uniform": {"runs": [], "scores": {}}},
    }
    for row, paths in rows.items():
        runs[row] = []
        for path in paths:
            run_ = run_dir(path)
            if not run_.has_trained_priors():
                raise ConfigError(f"row {row!r}: {path} holds no trained priors")
            runs[row].append((run_, chosen_resolution(run_)))
        entries = [{"run": str(p), "resolution": r, "saw_atc": saw_atc(d)} for p, (d, r) in zip(paths, runs[row])]
        record["rows"][row] = {"runs": entries, "scores": {}}
    for s in table_scenes:
        scores = scene_scores(s, _scene_priors(s, runs, settings.net.k, config.progress))
        record["rows"]["uniform"]["scores"][s.name] = [scores["uniform"]]
        for row, row_runs in runs.items():
            record["rows"][row]["scores"][s.name] = [
                scores[k] for i in range(len(row_runs)) if (k := f"{row}#{i}") in scores
            ]
        if config.progress:
            print(f"transfer_table: {s.name} done", flush=True)
    record["git_commit"] = pipeline.git_commit()
    out = RunDir(workdir)
    out.write_json(out.path / "table_transfer.json", record)
    out.write_text(out.path / "table_transfer.md", table(record))
    print(table(record))
    print(f"wrote {out.path}/table_transfer.md and table_transfer.json")
    return record


def _scene_priors(scene: Scene, runs: dict, k: int, progress: bool) -> dict[str, np.ndarray]:
    """ "<row>#<i>" -> the prior of each row's i-th run on the scene (a run that saw ATC skips the ATC scene)."""
    priors = {}
    for row, row_runs in runs.items():
        for i, (run_, resolution) in enumerate(row_runs):
            if scene.name == ATC_SCENE and saw_atc(run_):
                continue
            networks = {resolution: run_.prior_dir(resolution)}
            maps = pipeline.map_priors(networks, scene.env, None, k, progress=progress, unknown=scene.unknown)
            priors[f"{row}#{i}"] = next(iter(maps.values())).prior
    return priors


def _cell(values: list[float], fmt: str) -> str:
    if not values:
        return "seen"
    if len(values) == 1:
        return format(values[0], fmt)
    return f"{format(np.mean(values), fmt)} ({format(min(values), fmt)}..{format(max(values), fmt)})"


def _wins(bff: list[float], ff: list[float]) -> str:
    return "yes" if bff and min(b - f for b, f in zip(bff, ff)) >= 0 else "no" if bff else "-"


def table(record: dict) -> str:
    """Markdown: per scene a block of rows; columns L and % at n = 0, mean L over 50 trajectories with each
    alpha, FF's, and whether BFF is at or above FF (in every run) with each."""
    a, raw = record["alpha"], record["raw_alpha"]
    lines = [
        f"Models after each of the first {record['trajectories']} whole trajectories, alpha {a} and {raw}; "
        "trained rows: mean (min..max) over their runs; 'seen': the set was trained on that building.",
        "",
        f"| scene | prior | L at n = 0 | % at n = 0 | mean L, 50 trajectories, {a} | BFF >= FF | "
        f"mean L, {raw} | BFF >= FF | FF's mean L |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for scene in record["scenes"]:
        for row, entry in record["rows"].items():
            scores = entry["scores"][scene]
            bff, bff_raw = [s["mean_L_50"] for s in scores], [s["mean_L_50_raw"] for s in scores]
            ff = [s["mean_L_50_ff"] for s in scores]
            lines.append(
                f"| {scene} | {row} | {_cell([s['L0'] for s in scores], '.4f')} | "
                f"{_cell([s['percent0'] for s in scores], '.1f')} | {_cell(bff, '.4f')} | {_wins(bff, ff)} | "
                f"{_cell(bff_raw, '.4f')} | {_wins(bff_raw, ff)} | {_cell(ff, '.4f')} |"
            )
    return "\n".join(lines) + "\n"
