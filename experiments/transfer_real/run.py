"""Leave one real building out: train the prior on the other real scenes, score it on the one it never saw.

Every scene is made comparable first (`registry.load_comparable`): tracks
thinned to 1 Hz, directions from each second's step, standing (under
0.2 m/s) dropped alike everywhere, unknown map space as the registry says
(outside a camera's view free, unexplored space occupied). Fold `<scene>`
trains one network on all the others' people (`workdir/folds/<scene>/`,
resumable, checkpointed every epoch) and scores the scene: the paper's L at
n = 0 (in-sample, % of the way from uniform to the scene's own floor field)
and held-out log-score curves (models from the first n pool people, scored
on the evaluation people). Calibrated: the prior mixed with uniform by the
weight that maximises the mean n = 0 log score of the other folds' priors
on their own scenes (never the scene scored), and with a `companion`
network (e.g. the corpus set) blended in by a share fitted the same way.
Fold "all" trains on every scene, the network to ship, calibrated with the
weights fitted on all folds.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np

from bff_jax import plots
from bff_jax.calibration import (
    BLEND_GRID,
    TEMPER_GRID,
    blend,
    blend_scores,
    fit_blend,
    fit_temper,
    temper_scores,
    write_calibration,
)
from bff_jax.errors import ConfigError
from bff_jax.floor_field import floor_field, transition_counts
from bff_jax.grid import Grid
from bff_jax.heldout import FF_ONE, MAP_RULE, UNIFORM, HeldoutCurves, bff_name, heldout_curves, people_sizes
from bff_jax.io import corpus, registry
from bff_jax.likelihood import average_likelihood, percent_of_range
from bff_jax.prior.environments import (
    Environment,
    balanced_weights,
    comparable_source,
    observation_weights,
    pair_set,
)
from bff_jax.prior.inference import load_variables
from bff_jax.prior.nets import NetConfig, widen
from bff_jax.prior.prior_maps import PriorMap, prior_map_from_checkpoint
from bff_jax.prior.train import RESUME_FIELDS, fit
from bff_jax.scores import scores_from_counts
from bff_jax.trajectories import by_person_order
from experiments.common import pipeline
from experiments.common.rundir import RunDir, run_dir
from experiments.transfer_real.config import ALL, Config

RULES: tuple[str | float, ...] = (5.0, "eb-people")
RAW, CALIBRATED = "left out", "left out, calibrated"
WITHIN = 100  # the held-out target: BFF at or above the smoothed floor field for the first 100 pool people


@dataclasses.dataclass(frozen=True)
class Scene:
    """A comparable real scene with what training and scoring need.

    Attributes:
      loaded: the comparable scene (tracks, map, pool mask).
      grid: its 1 m floor-field grid.
      counts: (rows, cols, k) every person's observations: the training target when other folds train on it.
      env: the experiments' environment (for prior maps).
    """

    loaded: registry.Scene
    grid: Grid
    counts: np.ndarray
    env: pipeline.Environment

    @property
    def name(self) -> str:
        return self.loaded.entry.name


def load_scenes(config: Config) -> dict[str, Scene]:
    """The configured scenes, comparable; ConfigError naming those absent from `shared`."""
    if config.shared is None:
        raise ConfigError("shared: the folder with the real scenes is needed (e.g. --set shared=../shared/data)")
    shared = Path(config.shared)
    entries = [registry.entry(name) for name in config.scenes]
    missing = [f"{e.name} ({shared / str(e.folder)})" for e in entries if not (shared / str(e.folder)).is_dir()]
    if missing:
        raise ConfigError(f"shared: lacks {', '.join(missing)}; leave them out of --set scenes=...")
    out = {}
    for e in entries:
        loaded = registry.load_comparable(e.name, shared)
        order = by_person_order(loaded.tracks.person_id, loaded.tracks.time)
        loaded = dataclasses.replace(loaded, tracks=loaded.tracks[order], pool=loaded.pool[order])
        grid, t = loaded.grid(1.0), loaded.tracks
        counts = np.asarray(transition_counts(grid, t.x, t.y, t.motion_angle, config.net.k))
        env = pipeline.Environment(e.name, e.description, loaded.occupancy, grid, t, t)
        out[e.name] = Scene(loaded, grid, counts, env)
    return out


# Settings that do not change what a fold trains on or how.
NOT_TRAINING = ("progress", "folds", "people", "temper", "calibrate_by", "baselines", "companion")


def fold_record(config: Config, scenes: dict[str, Scene], fold: str) -> dict:
    """The settings.json of a fold: the settings and the scenes it trains on, with their sources and terms."""
    names = [n for n in scenes if n != fold]
    record: dict = config.to_dict() | {
        "fold": fold,
        "data_source": {
            "kind": "real",
            "scenes": {n: comparable_source(scenes[n].loaded, scenes[n].counts) for n in names},
        },
    }
    if config.corpus:
        record["data_source"]["corpus"] = corpus_source(config.corpus)
    return record


def corpus_source(name: str) -> dict:
    """What a fold trained with a corpus says of it: its folder and index (simulator, seeds)."""
    folder = corpus.default_corpus_dir() if name == SHIPPED else Path(name)
    index = corpus.read_index(folder)
    return {"folder": name, "index": {k: v for k, v in index.items() if k != "buildings"}}


def settings_differ(out: RunDir, record: dict) -> list[str]:
    """The fields in which a fold folder's settings.json differs from `record` (none where it has none)."""
    if not out.settings_file.is_file():
        return []
    as_read = json.loads(json.dumps(record))  # tuples as lists, as settings.json reads back
    saved, wanted = (_training_part(r) for r in (out.settings(), as_read))
    return sorted(k for k in set(saved) | set(wanted) if saved.get(k) != wanted.get(k))


def _training_part(record: dict) -> dict:
    """The fields of a fold's settings that fix what it trains (more epochs may follow: a run resumes)."""
    out = {k: v for k, v in record.items() if k not in NOT_TRAINING}
    out["train"] = {k: v for k, v in record.get("train", {}).items() if k in RESUME_FIELDS}
    if "net" in record:  # folds written before a network field existed hold it at its default
        out["net"] = NetConfig.from_dict(record["net"]).architecture()
    return out


def start_variables(config: Config) -> dict | None:
    """{'params', 'batch_stats'} of `config.start`'s network at the configured resolution, or None; one with
    fewer map layers or no concentration head is widened to the configured network (`nets.widen`)."""
    if config.start is None:
        return None
    saved, variables, _ = load_variables(run_dir(config.start, "start").prior_dir(config.resolutions[0]))
    if saved.architecture() == config.net.architecture():
        return variables
    return widen(variables, saved, config.net)


def check_no_leak(config: Config) -> None:
    """ConfigError where `start`, `companion` or a baseline was trained on a scene that a fold leaves out."""
    # A start network matters to the folds trained now; a companion to every fold the table scores; a
    # baseline to the left-out scene of each fold it is scored on.
    left_out = set(config.folds) - {ALL}
    scope = {"start": left_out, "companion": set(config.scenes), "baselines": left_out}
    for field, network in _networks(config):
        leaks = sorted(run_dir(network, field).seen_scenes() & scope[field]) if network else []
        if leaks:
            raise ConfigError(
                f"{field}: {network} was trained on {', '.join(leaks)}, which a fold leaves out; use a network "
                "that never saw them (pretrained:corpus) or none"
            )


SHIPPED = "shipped"  # config.corpus: the package's corpus


def corpus_environments(config: Config) -> list[Environment]:
    """The training buildings of `config.corpus` (none: no corpus) as environments."""
    if config.corpus is None:
        return []
    folder = corpus.default_corpus_dir() if config.corpus == SHIPPED else Path(config.corpus)
    buildings = corpus.load_corpus(folder, roles=("train",))
    if not buildings:
        raise ConfigError(f"corpus: {folder} has no training buildings")
    return [Environment(f"corpus:{b.name}", b.occupancy, b.grid, b.counts) for b in buildings]


def train_fold(
    config: Config, scenes: dict[str, Scene], fold: str, out: RunDir, init: dict | None, extra: list[Environment]
) -> Path:
    """Train (or resume) the fold's network on every scene but `fold` (and `extra`); returns its checkpoint folder."""
    names = [n for n in scenes if n != fold]
    record = fold_record(config, scenes, fold)
    differ = settings_differ(out, record)
    if differ:
        raise ConfigError(
            f"{out.path}: trained with other settings or data ({', '.join(differ)}); "
            "choose another --workdir or remove it"
        )
    out.write_settings(record)
    envs = [
        Environment(n, scenes[n].loaded.occupancy, scenes[n].grid, scenes[n].counts, scenes[n].loaded.entry.unknown)
        for n in names
    ] + extra
    resolution = config.resolutions[0]
    folder = out.prior_dir(resolution)
    pairs = pair_set(
        envs,
        resolution,
        config.net.window,
        min_count=config.min_cell_count,
        scales=config.net.scales,
        inputs=config.net.inputs,
    )
    pipeline.check_targets(folder, {"min_cell_count": config.min_cell_count, "train_cells": pairs.sizes()})
    weights = balanced_weights(pairs.group, config.balance) * observation_weights(
        pairs.observations, pairs.group, config.cell_weight
    )
    targets = pairs.counts() if config.train.loss == "dm" else pairs.targets
    started = time.perf_counter()
    result = fit(
        config.net,
        config.train,
        (pairs.windows, targets),
        None,
        folder,
        progress=config.progress,
        desc=f"fold {fold}",
        weights=weights,
        init=init,
    )
    plots.save_figure(plots.loss_figure(result.history), folder / "loss.png")
    add_compute(out, len(result.history), time.perf_counter() - started, len(pairs))
    return folder


def add_compute(out: RunDir, epochs: int, seconds: float, pairs: int) -> dict:
    """Add one call's training time to the fold's compute.json (calls that train no epoch add nothing)."""
    path = out.path / "compute.json"
    record = json.loads(path.read_text()) if path.is_file() else {"epochs": 0, "train_seconds": 0.0, "calls": 0}
    if epochs > record["epochs"]:
        record = {
            "epochs": epochs,
            "train_seconds": record["train_seconds"] + seconds,
            "calls": record["calls"] + 1,
            "pairs": pairs,
            "cpus": os.cpu_count(),
        }
        out.write_json(path, record)
    return record


def evaluation_counts(scene: Scene, k: int) -> tuple[np.ndarray, int]:
    """(rows, cols, k) counts of the scene's evaluation people, and all their observations (off-grid too)."""
    ev = scene.loaded.evaluation_tracks()
    return np.asarray(transition_counts(scene.grid, ev.x, ev.y, ev.motion_angle, k)), len(ev)


def score_fold(config: Config, scene: Scene, folder: Path, out: RunDir) -> dict:
    """The left-out scene's prior (saved as prior.npz) and its n = 0 numbers: the paper's L and % (in-sample,
    all tracks) and the held-out log score of every uniform share (`TEMPER_GRID`) and, with a companion,
    of every (companion share, uniform share) (`BLEND_GRID`)."""
    cached = out.path / "score.json"
    resolution = config.resolutions[0]
    maps = pipeline.map_priors(
        {resolution: folder},
        scene.env,
        None,
        config.net.k,
        progress=config.progress,
        unknown=scene.loaded.entry.unknown,
    )
    pm = next(iter(maps.values()))
    other = companion_prior(config, scene) if config.companion else None
    if cached.is_file():
        saved = json.loads(cached.read_text())
        same_companion = saved.get("companion_source") == (None if other is None else other.source)
        if saved.get("source") == pm.source and saved.get("companion") == config.companion and same_companion:
            return saved
    pm.save(out.path / "prior.npz")
    t = scene.loaded.tracks
    upper = average_likelihood(floor_field(scene.counts), scene.grid, t.x, t.y, t.motion_angle)
    L0 = average_likelihood(pm.prior, scene.grid, t.x, t.y, t.motion_angle)
    counts, n_eval = evaluation_counts(scene, config.net.k)
    record = {
        "scene": scene.name,
        "source": pm.source,
        "L0": L0,
        "upper_L": upper,
        "percent0": percent_of_range(L0, 1.0 / config.net.k, upper),
        "temper_grid": TEMPER_GRID.tolist(),
        "temper_log": temper_scores(pm.prior, counts, n_eval).tolist(),
        "companion": config.companion,
        "companion_source": None if other is None else other.source,
    }
    if other is not None:
        other.save(out.path / "companion.npz")
        record["blend_grid"] = BLEND_GRID.tolist()
        record["blend_log"] = blend_scores(pm.prior, other.prior, counts, n_eval).tolist()
    out.write_json(cached, record)
    return record


def companion_prior(config: Config, scene: Scene) -> PriorMap:
    """The companion network's prior map of the scene, uncalibrated (as a calibration blends it in)."""
    run_ = run_dir(str(config.companion), "companion")
    resolution = run_.best_resolution()
    return prior_map_from_checkpoint(
        run_.prior_dir(resolution),
        scene.loaded.occupancy,
        scene.grid,
        resolution,
        unknown=scene.loaded.entry.unknown,
        progress=config.progress,
        temper=0.0,
        source={"environment": scene.name},
    )


def network_prior(config: Config, scene: Scene, network: str) -> PriorMap:
    """A run's or shipped set's prior map of the scene, at the resolution of its lowest validation loss."""
    run_ = run_dir(network, "baselines")
    resolution = run_.best_resolution()
    maps = pipeline.map_priors(
        {resolution: run_.prior_dir(resolution)},
        scene.env,
        None,
        config.net.k,
        progress=config.progress,
        unknown=scene.loaded.entry.unknown,
    )
    return next(iter(maps.values()))


def curves_of(
    config: Config, scene: Scene, priors: dict[str, np.ndarray], concentrations: dict | None = None
) -> HeldoutCurves:
    pool, ev = scene.loaded.pool_tracks(), scene.loaded.evaluation_tracks()
    n_people = int(np.unique(pool.person_id).size)
    sizes = people_sizes(n_people if config.people == 0 else min(n_people, config.people))
    return heldout_curves(
        scene.grid,
        (pool.x, pool.y, pool.motion_angle, pool.person_id, pool.time),
        (ev.x, ev.y, ev.motion_angle, ev.person_id),
        people=sizes,
        priors=priors,
        alphas=RULES,
        k=config.net.k,
        concentrations=concentrations,
    )


def holds_within(curves: HeldoutCurves, model: str, baseline: str = FF_ONE, within: int = WITHIN) -> bool:
    """Whether `model`'s held-out log score is at or above `baseline`'s at every size up to `within` people."""
    sizes = curves.people <= within
    return bool(np.all(curves.scores[model]["log"][sizes] >= curves.scores[baseline]["log"][sizes]))


def row_of(scene: Scene, score: dict, weights: dict, curves: HeldoutCurves) -> dict:
    """One scene's line of the table: n = 0 (paper and held-out log), the weights, and the curve checks
    (with a concentration map, also of the curves with its alpha in each cell)."""
    raw, calibrated = bff_name(RAW, RULES[0]), bff_name(CALIBRATED, RULES[0])
    u = float(curves.scores[UNIFORM]["log"][0])
    mapped = {
        part: curves.summary(name) | {"within_100": holds_within(curves, name)}
        for part, name in (("raw", bff_name(RAW, MAP_RULE)), ("calibrated", bff_name(CALIBRATED, MAP_RULE)))
        if name in curves.scores
    }
    return ({"alpha_map": mapped} if mapped else {}) | {
        "scene": scene.name,
        "people": int(np.unique(scene.loaded.tracks.person_id).size),
        "observations": len(scene.loaded.tracks),
        "percent0": score["percent0"],
        "L0": score["L0"],
        "weights": weights,
        "uniform_log0": u,
        "raw": curves.summary(raw) | {"within_100": holds_within(curves, raw)},
        "calibrated": curves.summary(calibrated) | {"within_100": holds_within(curves, calibrated)},
        "own_ff_log": curves.upper["log"],
        "pool_people": curves.n_pool_people,
        "eval_people": curves.n_eval_people,
    }


def run(config: Config, workdir: Path) -> dict:
    """Train and score each fold, fit the calibration weights, write table.md and table.json, curves and figures."""
    if len(config.resolutions) != 1:
        raise ConfigError(f"resolutions: one input resolution per run, got {config.resolutions}")
    check_networks(config)
    scenes = load_scenes(config)
    pipeline.check_networks_fit(config, [s.loaded.occupancy for s in scenes.values()])
    check_no_leak(config)
    init = start_variables(config)
    extra = corpus_environments(config)
    root = RunDir(workdir)
    for fold in config.folds:
        out = RunDir(root.path / "folds" / fold)
        folder = train_fold(config, scenes, fold, out, init, extra)
        if fold != ALL:
            score_fold(config, scenes[fold], folder, out)
        print(f"transfer_real: fold {fold} done", flush=True)
    scores = scored_folds(config, scenes, root)
    record = table_record(config, scenes, scores, root)
    calibrate_all(config, scenes, root, record)
    root.write_json(root.path / "table.json", record)
    root.write_text(root.path / "table.md", table(record))
    print(table(record))
    return record


def _networks(config: Config) -> list[tuple[str, str | None]]:
    """(setting, network) of the networks a run takes from elsewhere: start, companion and each baseline."""
    return [("start", config.start), ("companion", config.companion), *(("baselines", b) for b in config.baselines)]


def check_networks(config: Config) -> None:
    """ConfigError, before any fold is trained, for a start, companion or baseline without trained networks."""
    for field, network in _networks(config):
        if network is not None and not run_dir(network, field).has_trained_priors():
            raise ConfigError(f"{field}: {network} holds no trained priors (settings.json and priors/<res>/)")


def scored_folds(config: Config, scenes: dict[str, Scene], root: RunDir) -> dict[str, dict]:
    """fold -> score.json of every scene's fold scored so far in `root` (this call's or an earlier one's)."""
    scores = {}
    for name in scenes:
        out = RunDir(root.path / "folds" / name)
        path = out.path / "score.json"
        if not path.is_file():
            continue
        differ = settings_differ(out, fold_record(config, scenes, name))
        if differ:
            print(f"transfer_real: fold {name} left out of the table: trained with other {', '.join(differ)}")
            continue
        score = json.loads(path.read_text())
        if score.get("companion") != config.companion:
            print(f"transfer_real: fold {name} left out of the table: scored with companion {score.get('companion')}")
            continue
        scores[name] = score
    return scores


def calibrate_all(config: Config, scenes: dict[str, Scene], root: RunDir, record: dict) -> None:
    """Give fold "all"'s network the weight fitted on every fold, once every scene's fold is scored."""
    folder = RunDir(root.path / "folds" / ALL).prior_dir(config.resolutions[0])
    scored = [r["scene"] for r in record["rows"]]
    weights = record["weights_all"]
    if weights is None or not (folder / "history.json").is_file():
        return
    differ = settings_differ(RunDir(root.path / "folds" / ALL), fold_record(config, scenes, ALL))
    if differ:
        print(f"transfer_real: fold {ALL} not calibrated: trained with other {', '.join(differ)}")
        return
    if set(scored) != set(scenes):
        print(f"transfer_real: fold {ALL} not calibrated: {len(scored)} of {len(scenes)} folds scored")
        return
    fitted = {
        "by": "experiments.transfer_real",
        "folds": scored,
        "score": f"{config.calibrate_by} n = 0 held-out log score",
    }
    companion = None
    if config.companion:
        resolution = run_dir(config.companion, "companion").best_resolution()
        companion = {"network": config.companion, "resolution": resolution, "share": weights["share"]}
    path = write_calibration(folder, weights["uniform"], fitted, companion)
    print(f"transfer_real: {path}: uniform share {weights['uniform']:.2f}, companion share {weights['share']:.2f}")


Weights = dict[str, float]  # {"share": the companion's, "uniform": uniform's}


def fitted_weights(scores: dict[str, dict], config: Config) -> tuple[dict[str, Weights], Weights | None]:
    """(fold -> weights fitted on the other folds, weights fitted on all); zeros where calibration is off or
    there is one fold. With a companion both shares are fitted (`fit_blend`), else the uniform one."""
    if not config.temper or len(scores) < 2:
        return {f: {"share": 0.0, "uniform": 0.0} for f in scores}, None

    def fit(rows: list) -> Weights:
        if config.companion:
            share, uniform = fit_blend(rows, objective=config.calibrate_by)
            return {"share": share, "uniform": uniform}
        return {"share": 0.0, "uniform": fit_temper(rows, objective=config.calibrate_by)}

    key = "blend_log" if config.companion else "temper_log"
    rows = {f: np.asarray(s[key]) for f, s in scores.items()}
    return {f: fit([r for g, r in rows.items() if g != f]) for f in rows}, fit(list(rows.values()))


def table_record(config: Config, scenes: dict[str, Scene], scores: dict[str, dict], root: RunDir) -> dict:
    weights, weights_all = fitted_weights(scores, config)
    rows = []
    for fold, score in scores.items():
        scene = scenes[fold]
        pm = PriorMap.load(root.path / "folds" / fold / "prior.npz")
        w = weights[fold]
        other = PriorMap.load(root.path / "folds" / fold / "companion.npz").prior if w["share"] > 0 else None
        priors = {RAW: pm.prior, CALIBRATED: np.asarray(blend(pm.prior, other, w["share"], w["uniform"]))}
        alpha_maps = None if pm.concentration is None else dict.fromkeys(priors, pm.concentration)
        curves = curves_of(config, scene, priors, alpha_maps)
        root.write_json(root.path / "curves" / f"{fold}.json", curves.to_dict() | {"scene": fold})
        rules = (*RULES, MAP_RULE) if alpha_maps else RULES
        shown = [UNIFORM, FF_ONE, *(bff_name(p, r) for p in priors for r in rules)]
        title = f"{fold} (left out): {scene.loaded.entry.description}"
        plots.save_figure(
            plots.heldout_figure({fold: curves}, [title], models=shown), root.path / "figures" / f"{fold}_heldout.png"
        )
        panels = {
            f"{fold}: prior (left out, calibrated {_weights_text(w)})": priors[CALIBRATED],
            f"{fold}: floor field (all people)": floor_field(scene.counts),
        }
        plots.save_figure(
            plots.map_of_dynamics_figure(panels, scene.grid, scene.loaded.occupancy),
            root.path / "figures" / f"{fold}_maps.png",
        )
        row = row_of(scene, score, w, curves)
        t = scene.loaded.tracks
        L0 = average_likelihood(priors[CALIBRATED], scene.grid, t.x, t.y, t.motion_angle)
        row["calibrated"] |= {"L0": L0, "percent0": percent_of_range(L0, 1.0 / config.net.k, score["upper_L"])}
        rows.append(row | {"baselines": baseline_scores(config, scene, curves)})
    return {
        "settings": config.to_dict(),
        "compute": compute(root),
        "rules": [str(r) for r in RULES],
        "rows": rows,
        "weights_all": weights_all,
        "summary": summary(rows),
        "git_commit": pipeline.git_commit(),
    }


def baseline_scores(config: Config, scene: Scene, curves: HeldoutCurves) -> dict[str, dict]:
    """Each baseline set's n = 0 numbers on the scene: the paper's L % and the held-out log score and %."""
    out = {}
    counts, n_eval = evaluation_counts(scene, config.net.k)
    t = scene.loaded.tracks
    u, upper = float(curves.scores[UNIFORM]["log"][0]), curves.upper["log"]
    upper_L = average_likelihood(floor_field(scene.counts), scene.grid, t.x, t.y, t.motion_angle)
    for name in config.baselines:
        pm = network_prior(config, scene, name)
        prior, resolution = pm.prior, pm.input_resolution
        log0 = scores_from_counts(prior, counts, n_eval).log_score
        L0 = average_likelihood(prior, scene.grid, t.x, t.y, t.motion_angle)
        out[name] = {
            "resolution": resolution,
            "percent0": percent_of_range(L0, 1.0 / config.net.k, upper_L),
            "log0": log0,
            "log_percent0": 100.0 * (log0 - u) / (upper - u),
        }
    return out


def compute(root: RunDir) -> dict:
    """fold -> its compute.json, and the total training time in core-hours (seconds x CPUs / 3600)."""
    folds = {p.parent.name: json.loads(p.read_text()) for p in sorted((root.path / "folds").glob("*/compute.json"))}
    core_hours = sum(f["train_seconds"] * f.get("cpus", 1) for f in folds.values()) / 3600
    return {"folds": folds, "core_hours": core_hours}


def summary(rows: list[dict]) -> dict:
    """Means and the issue's checks over the scored folds."""
    if not rows:
        return {}
    out: dict = {
        "mean_percent0": float(np.mean([r["percent0"] for r in rows])),
        "min_percent0": float(np.min([r["percent0"] for r in rows])),
    }
    out["calibrated"] = {"mean_percent0": float(np.mean([r["calibrated"]["percent0"] for r in rows]))}
    for part in ("raw", "calibrated"):
        out[part] = out.get(part, {}) | {
            "mean_log_percent0": float(np.mean([r[part]["log_percent0"] for r in rows])),
            "above_uniform": sum(r[part]["log0"] > r["uniform_log0"] for r in rows),
            "within_100": sum(r[part]["within_100"] for r in rows),
        }
        if all(part in r.get("alpha_map", {}) for r in rows):
            out[part]["within_100_alpha_map"] = sum(r["alpha_map"][part]["within_100"] for r in rows)
    out["scenes"] = len(rows)
    for name in rows[0].get("baselines", {}):
        out[name] = {
            "mean_percent0": float(np.mean([r["baselines"][name]["percent0"] for r in rows])),
            "mean_log_percent0": float(np.mean([r["baselines"][name]["log_percent0"] for r in rows])),
            "above_uniform": sum(r["baselines"][name]["log0"] > r["uniform_log0"] for r in rows),
        }
    return out


def table(record: dict) -> str:
    """The leave-one-out table in Markdown: the fold's prior raw and calibrated, then each baseline at n = 0."""
    rows, s = record["rows"], record["summary"]
    baselines = list(rows[0]["baselines"]) if rows else []
    head = (
        "| left out | people | L % n=0 | log n=0 | log % | companion, uniform share | calibrated L % | log n=0 "
        "| log % | ≥ FF(α=1) to 100 (raw, calibrated) |"
    )
    head += "".join(f" {_short(b)} L % | {_short(b)} log % |" for b in baselines)
    lines = [head, "|" + "---|" * (10 + 2 * len(baselines))]
    for r in rows:
        raw, cal = r["raw"], r["calibrated"]
        line = (
            f"| {r['scene']} | {r['people']} | {r['percent0']:.1f} | {raw['log0']:.3f} | {raw['log_percent0']:.1f} "
            f"| {_weights_text(r['weights'])} | {cal['percent0']:.1f} | {cal['log0']:.3f} | {cal['log_percent0']:.1f} "
            f"| {_yes(raw['within_100'])}, {_yes(cal['within_100'])} |"
        )
        line += "".join(
            f" {r['baselines'][b]['percent0']:.1f} | {r['baselines'][b]['log_percent0']:.1f} |" for b in baselines
        )
        lines.append(line)
    if s:
        w = "" if record["weights_all"] is None else _weights_text(record["weights_all"])
        line = (
            f"| mean of {s['scenes']} | | {s['mean_percent0']:.1f} | | {s['raw']['mean_log_percent0']:.1f} | {w} "
            f"| {s['calibrated']['mean_percent0']:.1f} | | {s['calibrated']['mean_log_percent0']:.1f} "
            f"| {s['raw']['within_100']}, {s['calibrated']['within_100']} of {s['scenes']} |"
        )
        line += "".join(f" {s[b]['mean_percent0']:.1f} | {s[b]['mean_log_percent0']:.1f} |" for b in baselines)
        lines.append(line)
    lines.append(f"\n(uniform: log score {np.log(1 / 8):.3f} nats/obs at n = 0, 0 %)")
    by = {"mean": "mean", "worst": "lowest"}[record["settings"]["calibrate_by"]]
    lines.append(f"\nCalibration: each fold's weights maximise the other folds' {by} n = 0 held-out log score.")
    if s and "within_100_alpha_map" in s["raw"]:
        each = ", ".join(
            f"{r['scene']} " + "/".join(_yes(r["alpha_map"][part]["within_100"]) for part in ("raw", "calibrated"))
            for r in rows
        )
        lines.append(
            f"\nWith the network's concentration map as each cell's alpha, ≥ FF(α=1) to 100 (raw/calibrated): {each}; "
            f"{s['raw']['within_100_alpha_map']}, {s['calibrated']['within_100_alpha_map']} of {s['scenes']}."
        )
    return "\n".join(lines) + "\n"


def _weights_text(w: Weights) -> str:
    return f"{w['share']:.2f}, {w['uniform']:.2f}"


def _yes(value: bool) -> str:
    return "yes" if value else "no"


def _short(name: str) -> str:
    return name.removeprefix("pretrained:")
