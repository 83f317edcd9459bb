"""Score a prior set on the real scenes no network saw (THÖR3, eth, hotel) at n = 0.

The scores decide which shipped set `bff prior` and the transfer
experiments use by default: `ship_priors` records them in the package's
manifest. Each scene is built as its transfer experiment builds it, so the
numbers are theirs.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from bff_jax import pretrained
from bff_jax.errors import ConfigError
from bff_jax.likelihood import UNIFORM
from experiments.common import pipeline, scenes
from experiments.common.rundir import RunDir, run_dir
from experiments.common.settings import Settings, preset
from experiments.score_priors.config import Config

SCORES = "transfer_scores.json"


def score(run: RunDir, data_root: Path, progress: bool = True) -> dict:
    """{"percent": {scene: {resolution: %}}, "L": ..., "upper_bound": {scene: L}, "mean_percent": ...} at n = 0."""
    cpu: Settings = preset("cpu")
    settings = dataclasses.replace(run.settings_for_priors(cpu), max_n=0)
    percent: dict[str, dict[str, float]] = {}
    values: dict[str, dict[str, float]] = {}
    upper = {}
    for name, (env, unknown) in scenes.unseen_real_scenes(data_root, settings).items():
        maps = pipeline.map_priors(run.prior_dirs(), env, None, settings.net.k, progress=progress, unknown=unknown)
        table = pipeline.evaluate(env, maps, settings).table(0)
        percent[name] = {f"{r:g}": table[f"BFF({pipeline.resolution_label(r)})"]["percent"] for r in run.resolutions()}
        values[name] = {f"{r:g}": table[f"BFF({pipeline.resolution_label(r)})"]["L"] for r in run.resolutions()}
        values[name]["uniform"] = table[UNIFORM]["L"]
        upper[name] = table["upper bound"]["L"]
    record = {"scenes": list(pretrained.SCORED_SCENES), "percent": percent, "L": values, "upper_bound": upper}
    means = {
        r: sum(percent[s][r] for s in pretrained.SCORED_SCENES) / len(pretrained.SCORED_SCENES)
        for r in percent[pretrained.SCORED_SCENES[0]]
    }
    return record | {
        "mean_percent": means,
        "n": 0,
        "data_root": str(data_root),
        "min_speed": settings.min_speed,
        "missing": settings.missing,
        "git_commit": pipeline.git_commit(),
    }


def run(config: Config, workdir: Path) -> dict:
    """Score the priors and write `workdir`/transfer_scores.json; returns the record."""
    if config.priors is None or config.data_root is None:
        raise ConfigError(
            "priors and data_root are required: --set priors=RUN_OR_pretrained:NAME --set data_root=../shared/data"
        )
    source = run_dir(config.priors)
    record = score(source, Path(config.data_root), config.progress)
    out = RunDir(workdir)
    path = out.write_json(out.path / SCORES, record | {"priors": str(config.priors)})
    for scene, row in record["percent"].items():
        print(f"{scene:>6}: " + ", ".join(f"{r} m/px {p:.1f} %" for r, p in row.items()))
    print("  mean: " + ", ".join(f"{r} m/px {p:.1f} %" for r, p in record["mean_percent"].items()))
    print(f"written to {path}")
    return record
