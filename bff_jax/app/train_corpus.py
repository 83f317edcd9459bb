"""Train priors on many buildings: the corpus' training buildings, and the real ATC training hours if given.

One network per input resolution of the settings, as `train_atc` does, in
the same run layout (so `transfer_thor --priors`, `bff prior` and the
transfer table read it). Each epoch samples pairs with weights that keep big
buildings from dominating (`environments.balanced_weights`); the best epoch
is chosen on the corpus' validation buildings, never on its test buildings.
"""

from __future__ import annotations

import json
from pathlib import Path

from bff_jax import plots
from bff_jax.app import pipeline, real_atc
from bff_jax.app.rundir import RunDir
from bff_jax.app.settings import Settings
from bff_jax.io import atc_hourly, corpus, datasets
from bff_jax.parallel import data_mesh
from bff_jax.prior.environments import (
    CELL_WEIGHTS,
    Environment,
    balanced_weights,
    observation_weights,
    pair_set,
)
from bff_jax.prior.train import RESUME_FIELDS, fit

DEFAULT_OUT = Path("runs/train_corpus")
DEFAULT_BALANCE = 0.5
ATC_TRAIN_HOURS = "9-14"  # the real-data issue's training hours; 15-20 stay unseen for the transfer table
ATC_NAME = "atc-real-train-hours"


def corpus_environments(corpus_dir: str | Path, role: str) -> list[Environment]:
    """The corpus buildings of one role as training environments (counts at the simulated tracker's rate)."""
    buildings = corpus.load_corpus(corpus_dir, roles=(role,))
    if not buildings:
        raise ValueError(f"{corpus_dir}: no {role} buildings")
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
        "dataset": f"{real_atc.DATASET}, research use only",
        "citation": real_atc.CITATION,
        "terms": real_atc.TERMS,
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
        raise ValueError(
            f"{out.path}: made from other data or settings (run folder, requested): {'; '.join(differ)} "
            f"(to start afresh, choose another --out or remove {out.path})"
        )


def run(
    settings: Settings,
    workdir: str | Path,
    corpus_dir: str | Path,
    atc_dir: str | Path | None = None,
    balance: float = DEFAULT_BALANCE,
    cell_weight: str = "none",
    progress: bool = True,
) -> dict[float, Path]:
    """Train one network per resolution under `workdir`/priors/ (resuming from checkpoints); returns their folders.

    Args:
      balance: the sampler's power (`environments.balanced_weights`).
      cell_weight: also weigh cells by their observations ("none", "sqrt", "log"; `observation_weights`).
    """
    if cell_weight not in CELL_WEIGHTS:
        raise ValueError(f"cell_weight: must be one of {', '.join(CELL_WEIGHTS)}, got {cell_weight!r}")
    if not 0.0 <= balance <= 1.0:
        raise ValueError(f"balance: must lie in [0, 1], got {balance}")
    if settings.grid_resolution != 1.0 or settings.min_speed != corpus.MIN_SPEED:
        raise ValueError(
            f"grid_resolution and min_speed: a corpus holds counts on 1 m cells of observations of at least "
            f"{corpus.MIN_SPEED} m/s; got {settings.grid_resolution} m and {settings.min_speed} m/s"
        )
    train_envs = corpus_environments(corpus_dir, "train")
    val_envs = corpus_environments(corpus_dir, "validation")
    source: dict = {
        "kind": "corpus",
        "corpus": str(corpus_dir),
        "corpus_index": {k: v for k, v in corpus.read_index(corpus_dir).items() if k != "buildings"},
        "train_buildings": [e.name for e in train_envs],
        "validation_buildings": [e.name for e in val_envs],
        "balance": balance,
        "cell_weight": cell_weight,
    }
    if atc_dir is not None:
        atc, source["atc"] = atc_environment(atc_dir, settings)
        train_envs.append(atc)
    out = RunDir(Path(workdir))
    record = settings.to_dict() | {"data_source": source}
    _check_same_run(out, record)
    written = [out.write_settings(record)]
    mesh = data_mesh() if settings.data_parallel else None
    dirs = out.prior_dirs(settings.resolutions)
    m, w = settings.min_cell_count, settings.net.window
    for resolution, folder in dirs.items():
        train = pair_set(train_envs, resolution, w, min_count=m, scales=settings.net.scales)
        val = pair_set(val_envs, resolution, w, min_count=m, scales=settings.net.scales)
        targets = {
            "min_cell_count": m,
            "train_cells": train.sizes(),
            "val_cells": val.sizes(),
            "balance": balance,
            "cell_weight": cell_weight,
        }
        try:
            pipeline.check_targets(folder, targets)
        except ValueError as err:
            raise ValueError(f"{err} (to start afresh, choose another --out or remove {out.path})") from None
        result = fit(
            settings.net,
            settings.train,
            (train.windows, train.targets),
            (val.windows, val.targets),
            folder,
            progress=progress,
            desc=f"corpus prior {pipeline.resolution_label(resolution)}/px",
            mesh=mesh,
            weights=None
            if balance == 0 and cell_weight == "none"
            else balanced_weights(train.group, balance)
            * observation_weights(train.observations, train.group, cell_weight),
        )
        written.append(plots.save_figure(plots.loss_figure(result.history), folder / "loss.png"))
    print(
        f"train_corpus: {len(train_envs)} training environments, {len(val_envs)} validation buildings; "
        f"networks in {', '.join(str(p) for p in dirs.values())}"
    )
    print(json.dumps(source, indent=1))
    return dirs
