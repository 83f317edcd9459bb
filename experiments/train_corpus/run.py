"""Train priors on many buildings: the corpus' training buildings, and real scenes if given (the ATC
training hours, or any real scene of the registry, made comparable).

One network per input resolution of the settings, as `train_atc` does, in
the same run layout (so `transfer_thor --set priors=RUN`, `bff prior` and the
transfer table read it). Each epoch samples pairs with weights that keep big
buildings from dominating (`environments.balanced_weights`); the best epoch
is chosen on the corpus' validation buildings, never on its test buildings.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from bff_jax import plots
from bff_jax.errors import ConfigError
from bff_jax.io import atc_hourly, corpus, datasets
from bff_jax.parallel import data_mesh
from bff_jax.prior.environments import (
    Environment,
    balanced_weights,
    comparable_environment,
    observation_weights,
    pair_set,
)
from bff_jax.prior.train import RESUME_FIELDS, fit
from experiments.common import pipeline, scenes
from experiments.common.rundir import RunDir
from experiments.common.settings import Settings
from experiments.train_corpus.config import Config

ATC_TRAIN_HOURS = "9-14"  # the real-data issue's training hours; 15-20 stay unseen for the transfer table
ATC_NAME = "atc-real-train-hours"


def corpus_environments(corpus_dir: str | Path, role: str) -> list[Environment]:
    """The corpus buildings of one role as training environments (counts at the simulated tracker's rate)."""
    buildings = corpus.load_corpus(corpus_dir, roles=(role,))
    if not buildings:
        raise ConfigError(f"{corpus_dir}: no {role} buildings")
    return [Environment(b.name, b.occupancy, b.grid, b.counts) for b in buildings]


def atc_environment(data_dir: str | Path, settings: Settings) -> tuple[Environment, dict]:
    """The real ATC training hours (their _train files) as one environment, and where they came from."""
    occupancy = atc_hourly.load_map(data_dir)
    grid = datasets.floor_field_grid(occupancy, datasets.ATC_GRID_ORIGIN, settings.grid_resolution)
    hours = atc_hourly.load_hours(data_dir, atc_hourly.parse_hours(ATC_TRAIN_HOURS), ("train",), settings.min_speed)
    counts = pipeline.counts_of(grid, hours.tracks, settings.net.k)
    source = {
        "path": str(data_dir),
        "hours": ATC_TRAIN_HOURS,
        "files": list(hours.files),
        "observations": len(hours.tracks),
        "dataset": f"{scenes.ATC_DATASET}, research use only",
        "citation": scenes.ATC_CITATION,
        "terms": scenes.ATC_TERMS,
    }
    return Environment(ATC_NAME, occupancy, grid, counts), source


RUN_FIELDS = ("train_buildings", "validation_buildings", "balance", "cell_weight")


def _check_same_run(out: RunDir, record: dict) -> None:
    """Refuse, before anything is written, to continue a run folder made from other data or settings."""
    if not out.settings_file.is_file():
        return
    saved = out.settings()
    old, new = saved.get("data_source", {}), record["data_source"]
    differ = [f"{k} {old.get(k)!r} vs {new.get(k)!r}" for k in RUN_FIELDS if old.get(k) != new.get(k)]
    if Path(str(old.get("corpus"))).resolve() != Path(str(new.get("corpus"))).resolve():
        differ.append(f"corpus {old.get('corpus')!r} vs {new.get('corpus')!r}")
    if old.get("corpus_index") != new.get("corpus_index"):
        differ.append("the corpus index (format, seed, size or simulator)")
    if sorted(old.get("scenes", {})) != sorted(new.get("scenes", {})):
        differ.append(f"real scenes {sorted(old.get('scenes', {}))} vs {sorted(new.get('scenes', {}))}")
    if ("atc" in old) != ("atc" in new):
        differ.append(
            f"ATC hours {'given' if 'atc' in old else 'not given'} vs {'given' if 'atc' in new else 'not given'}"
        )
    net_old = {k: v for k, v in saved.get("net", {}).items() if k != "conv"}
    if net_old != {k: v for k, v in record["net"].items() if k != "conv"}:
        differ.append("network settings")
    train_old, train_new = saved.get("train", {}), record["train"]
    differ += [
        f"{k} {train_old.get(k)!r} vs {train_new[k]!r}" for k in RESUME_FIELDS if train_old.get(k) != train_new[k]
    ]
    if differ:
        raise ConfigError(
            f"{out.path}: made from other data or settings (run folder, requested): {'; '.join(differ)} "
            f"(to start afresh, choose another --workdir or remove {out.path})"
        )


def run(config: Config, workdir: Path) -> dict[float, Path]:
    """Train one network per resolution under `workdir`/priors/ (resuming from checkpoints); returns their folders."""
    if config.grid_resolution != 1.0 or config.min_speed != corpus.MIN_SPEED:
        raise ConfigError(
            f"grid_resolution and min_speed: a corpus holds counts on 1 m cells of observations of at least "
            f"{corpus.MIN_SPEED} m/s; got {config.grid_resolution} m and {config.min_speed} m/s"
        )
    corpus_dir = Path(config.corpus) if config.corpus else corpus.default_corpus_dir()
    train_envs = corpus_environments(corpus_dir, "train")
    val_envs = corpus_environments(corpus_dir, "validation")
    source: dict = {
        "kind": "corpus",
        "corpus": str(corpus_dir),
        "corpus_index": {k: v for k, v in corpus.read_index(corpus_dir).items() if k != "buildings"},
        "train_buildings": [e.name for e in train_envs],
        "validation_buildings": [e.name for e in val_envs],
        "balance": config.balance,
        "cell_weight": config.cell_weight,
    }
    if config.atc is not None:
        atc, source["atc"] = atc_environment(config.atc, config)
        train_envs.append(atc)
    if config.scenes:
        source["scenes"] = {}
        for name in config.scenes:
            env, source["scenes"][name] = comparable_environment(name, config.shared, config.net.k)
            train_envs.append(env)
    pipeline.check_networks_fit(config, [e.occupancy for e in train_envs + val_envs])
    out = RunDir(workdir)
    record = config.to_dict() | {"data_source": source}
    _check_same_run(out, record)
    out.write_settings(record)
    dirs = out.prior_dirs(config.resolutions)
    for resolution, folder in dirs.items():
        _train_one(config, train_envs, val_envs, resolution, folder, out)
    print(
        f"train_corpus: {len(train_envs)} training environments, {len(val_envs)} validation buildings; "
        f"networks in {', '.join(str(p) for p in dirs.values())}"
    )
    print(json.dumps(source, indent=1))
    return dirs


def _train_one(config: Config, train_envs, val_envs, resolution: float, folder: Path, out: RunDir) -> None:
    m, w = config.min_cell_count, config.net.window
    train = pair_set(train_envs, resolution, w, min_count=m, scales=config.net.scales, inputs=config.net.inputs)
    val = pair_set(val_envs, resolution, w, min_count=m, scales=config.net.scales, inputs=config.net.inputs)
    targets = {
        "min_cell_count": m,
        "train_cells": train.sizes(),
        "val_cells": val.sizes(),
        "balance": config.balance,
        "cell_weight": config.cell_weight,
        "train_counts": pipeline.digest(np.concatenate([np.ravel(e.counts) for e in train_envs])),
        "val_counts": pipeline.digest(np.concatenate([np.ravel(e.counts) for e in val_envs])),
    }
    try:
        pipeline.check_targets(folder, targets)
    except ConfigError as err:
        raise ConfigError(f"{err} (to start afresh, choose another --workdir or remove {out.path})") from None
    weighted = config.balance != 0 or config.cell_weight != "none"
    weights = (
        balanced_weights(train.group, config.balance)
        * observation_weights(train.observations, train.group, config.cell_weight)
        if weighted
        else None
    )
    result = fit(
        config.net,
        config.train,
        (train.windows, train.counts() if config.train.loss == "dm" else train.targets),
        (val.windows, val.counts() if config.train.loss == "dm" else val.targets),
        folder,
        progress=config.progress,
        desc=f"corpus prior {pipeline.resolution_label(resolution)}/px",
        mesh=data_mesh() if config.data_parallel else None,
        weights=weights,
    )
    plots.save_figure(plots.loss_figure(result.history), folder / "loss.png")
