"""Alpha fitted on raw counts against alpha fitted on effective counts (each person once per cell), held out.

For each scene and sample size n the first n observations (time order) build
both models, alpha is fitted by empirical Bayes on their counts, and the
observations after the first n score them: mean log likelihood (a proper
score) and the paper's average likelihood L. Raw: (q + a p) / (N + a) with a
fitted on q. Effective: (q_eff + a p) / (P + a) with a fitted on q_eff =
q P / N, P the people seen per cell (`bff_jax.effective_counts`).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from bff_jax import alpha as alpha_fit
from bff_jax import pretrained
from bff_jax._files import atomic_path
from bff_jax.directions import direction_bins
from bff_jax.effective_counts import effective_counts, people_per_cell
from bff_jax.errors import ConfigError
from bff_jax.io import atc_hourly, datasets, ewap, thor
from bff_jax.likelihood import average_likelihood
from bff_jax.tables import markdown_table
from experiments.common import pipeline, scenes
from experiments.effective_alpha.config import Config

SIZES = (100, 300, 1000, 3000, 10000, 30000)
FIXED_ALPHA = 5.0


def _models(prior, grid, fit, k):
    q = pipeline.counts_of(grid, fit, k).astype(np.float64)
    people = people_per_cell(grid, fit.person_id, fit.x, fit.y)
    q_eff = effective_counts(q, people)
    a_raw = alpha_fit.fit_alpha(prior, q)
    a_eff = alpha_fit.fit_alpha(prior, q_eff)
    n, p = q.sum(-1, keepdims=True), people[..., None].astype(np.float64)
    return {
        "raw, alpha 5": (q + FIXED_ALPHA * prior) / (n + FIXED_ALPHA),
        "raw, fitted alpha": (q + a_raw * prior) / (n + a_raw),
        "effective, fitted alpha": (q_eff + a_eff * prior) / (p + a_eff),
    }, {"raw": a_raw, "effective": a_eff}


def _log_likelihood(model, grid, tracks, k):
    row, col, inside = (np.asarray(a) for a in grid.cell_index(tracks.x, tracks.y))
    b = np.asarray(direction_bins(np.asarray(tracks.motion_angle), k))
    d = np.where(inside, model[row, col, b], 1.0 / k)
    return float(np.mean(np.log(np.maximum(d, 1e-12))))


def scene_study(name, env, prior, k) -> dict:
    tracks = env.evaluation[np.argsort(env.evaluation.time, kind="stable")]
    rows = {}
    for n in SIZES:
        if n > len(tracks) // 2:
            break
        models, alphas = _models(prior, env.grid, tracks[:n], k)
        rest = tracks[n:]
        rows[n] = {
            "alpha": alphas,
            "log_likelihood": {m: _log_likelihood(d, env.grid, rest, k) for m, d in models.items()},
            "L": {m: average_likelihood(d, env.grid, rest.x, rest.y, rest.motion_angle) for m, d in models.items()},
            "people": int(np.unique(tracks.person_id[:n]).size),
        }
    return {"scene": name, "label": env.label, "observations": len(tracks), "by_n": rows}


def environments(settings: Config, shared: Path | None) -> dict[str, tuple[pipeline.Environment, str]]:
    """Scene name -> (environment, the shipped prior set scored on it)."""
    data = datasets.default_data_dir()
    envs = {"sim mall, day 2": (pipeline.load_atc(data, settings)[0], "sim-mall")}
    envs["sim library"] = (pipeline.load_kth(data, settings), "sim-mall")
    if shared is None:
        return envs
    atc_dir = shared / scenes.ATC_DIR
    if atc_dir.is_dir():
        occupancy = atc_hourly.load_map(atc_dir)
        grid = datasets.floor_field_grid(occupancy, datasets.ATC_GRID_ORIGIN, settings.grid_resolution)
        hours = atc_hourly.parse_hours("15-20")
        test = atc_hourly.load_hours(atc_dir, hours, atc_hourly.PARTS, settings.min_speed).tracks
        envs["ATC real, 15-20 h"] = (pipeline.Environment("atc", "ATC 15-20", occupancy, grid, test, test), "atc-real")
    if (shared / scenes.THOR_DIR).is_dir():
        envs["THÖR3"] = (scenes.thor_environment(thor.load_room(shared / scenes.THOR_DIR), settings), "atc-real")
    if (shared / scenes.EWAP_DIR).is_dir():
        for scene in ewap.SCENE_NAMES:
            env = scenes.ewap_environment(ewap.load_scene(shared / scenes.EWAP_DIR, f"seq_{scene}"), settings)
            envs[scene] = (env, "atc-real")
    return envs


def run(config: Config, workdir: Path) -> dict:
    """The held-out study on every scene there is: the simulated ones, and the real ones under `config.shared`."""
    shared = Path(config.shared) if config.shared else None
    if shared is not None and not shared.is_dir():
        raise ConfigError(f"shared: {shared}: no such folder")
    if shared is not None:
        missing = scenes.missing_real_dirs(shared)
        if len(missing) == len(scenes.REAL_DIRS):
            raise ConfigError(f"shared: {shared} holds none of {', '.join(scenes.REAL_DIRS)}/ (the folder above them?)")
        if missing:
            print(f"effective_alpha: {shared} has no {', '.join(missing)}/: those scenes are left out", file=sys.stderr)
    out = Path(workdir)
    out.mkdir(parents=True, exist_ok=True)
    records = {}
    k = config.net.k
    for name, (env, set_name) in environments(config, shared).items():
        prior_set = pretrained.load(set_name)
        resolution, _ = prior_set.best_resolution()
        unknown = scenes.EWAP_UNKNOWN_AS if env.name in ewap.SCENE_NAMES else 1.0
        networks = {resolution: prior_set.checkpoint(resolution)}
        pm = pipeline.map_priors(networks, env, None, k, progress=config.progress, unknown=unknown)
        prior = np.asarray(next(iter(pm.values())).prior, np.float64)
        records[name] = scene_study(name, env, prior, k) | {
            "prior": f"pretrained:{set_name} {resolution:g} m",
            "settings": config.to_dict(),
        }
        print(f"{name}: done", flush=True)
    with atomic_path(out / "effective_alpha.json") as tmp:
        tmp.write_text(json.dumps(records, indent=1))
    text = table(records)
    with atomic_path(out / "effective_alpha.md") as tmp:
        tmp.write_text(text)
    print(text)
    return records


def table(records: dict) -> str:
    header = [
        "scene",
        "prior",
        "n",
        "people",
        "alpha raw",
        "alpha eff",
        "log-lik raw a=5",
        "raw fitted",
        "effective fitted",
        "L raw a=5",
        "raw fitted",
        "effective fitted",
    ]
    rows = []
    for name, r in records.items():
        for n, v in r["by_n"].items():
            ll, L = v["log_likelihood"], v["L"]
            rows.append(
                [
                    name,
                    r["prior"],
                    f"{int(n):,}",
                    f"{v['people']:,}",
                    f"{v['alpha']['raw']:.3g}",
                    f"{v['alpha']['effective']:.3g}",
                    *(f"{ll[m]:.4f}" for m in ll),
                    *(f"{L[m]:.4f}" for m in L),
                ]
            )
    return markdown_table(header, rows)
