"""Score a prior set on the real scenes no network saw (THÖR3, eth, hotel) at n = 0, and record it with the set.

The scores decide which shipped set `bff prior` and the transfer
experiments use by default (`rundir.default_pretrained`). Each scene is
built as its transfer experiment builds it, so the numbers are theirs.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from bff_jax.app import pipeline, transfer_eth, transfer_thor
from bff_jax.app.rundir import TRANSFER_SCORES, UNSEEN_REAL_SCENES, RunDir, mean_transfer_percent
from bff_jax.app.settings import preset
from bff_jax.io import ewap, thor
from bff_jax.likelihood import UNIFORM

THOR_DIR, EWAP_DIR = "thor", "ewap"


def environments(data_root: Path, settings) -> dict[str, tuple[pipeline.Environment, float]]:
    """scene -> (environment, the `unknown` its transfer experiment maps priors with)."""
    room = thor.load_room(data_root / THOR_DIR, settings.min_speed)
    envs = {"thor3": (transfer_thor.environment(room, settings), 1.0)}
    for name in ewap.SCENE_NAMES:
        scene = ewap.load_scene(data_root / EWAP_DIR, f"seq_{name}")
        envs[name] = (pipeline.ewap_environment(scene, settings), transfer_eth.UNKNOWN_AS)
    return envs


def score(run: RunDir, data_root: str | Path, progress: bool = True) -> dict:
    """{"percent": {scene: {resolution: %}}, "L": ..., "upper_bound": {scene: L}, "mean_percent": ...} at n = 0."""
    data_root = Path(data_root)
    settings = dataclasses.replace(run.settings_for_priors(preset("cpu")), max_n=0)
    percent: dict[str, dict[str, float]] = {}
    values: dict[str, dict[str, float]] = {}
    upper = {}
    for name, (env, unknown) in environments(data_root, settings).items():
        maps = pipeline.map_priors(run.prior_dirs(), env, None, settings.net.k, progress=progress, unknown=unknown)
        table = pipeline.evaluate(env, maps, settings).table(0)
        percent[name] = {f"{r:g}": table[f"BFF({pipeline.resolution_label(r)})"]["percent"] for r in run.resolutions()}
        values[name] = {f"{r:g}": table[f"BFF({pipeline.resolution_label(r)})"]["L"] for r in run.resolutions()}
        values[name]["uniform"] = table[UNIFORM]["L"]
        upper[name] = table["upper bound"]["L"]
    record = {"scenes": list(UNSEEN_REAL_SCENES), "percent": percent, "L": values, "upper_bound": upper}
    record["mean_percent"] = {f"{r:g}": m for r, m in mean_transfer_percent(record).items()}
    return record | {
        "n": 0,
        "data_root": str(data_root),
        "min_speed": settings.min_speed,
        "missing": settings.missing,
        "git_commit": pipeline.git_commit(),
    }


def run(run_dir: RunDir, data_root: str | Path, progress: bool = True) -> Path:
    """Score `run_dir` and write its transfer_scores.json; returns the file."""
    return run_dir.write_json(run_dir.path / TRANSFER_SCORES, score(run_dir, data_root, progress))
