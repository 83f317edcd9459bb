"""Score a prior set at n = 0 on the real scenes no network saw (THÖR3, eth, hotel): held-out log score and L.

The held-out log score decides which shipped set `bff prior` and the
transfer experiments use by default (`bff_jax.pretrained.SCORE`): at n = 0
a model is its prior, scored here on each scene's evaluation people (the
registry's split, `bff_jax.io.registry`), as % of the way from uniform to
those people's own floor field. Beside it the paper's L and % at n = 0 on all
of the scene's tracks (the paper's protocol). `ship_priors` records the
scores in the package's manifest; with `manifest` set, this experiment
writes them into the manifest entry of the `pretrained:NAME` it scored and
chooses the default again.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from bff_jax import pretrained
from bff_jax._files import atomic_path
from bff_jax.errors import ConfigError
from bff_jax.floor_field import floor_field, transition_counts
from bff_jax.io import registry
from bff_jax.likelihood import percent_of_range
from bff_jax.prior.prior_maps import prior_map_from_checkpoint
from bff_jax.scores import score_report, scores_from_counts
from experiments.common import pipeline
from experiments.common.rundir import RunDir, run_dir
from experiments.common.settings import Settings, preset
from experiments.score_priors.config import Config

SCORES = "transfer_scores.json"


def _scene_scores(scene: registry.Scene, prior: np.ndarray, grid) -> dict:
    """The prior's held-out log score on the evaluation people and L on all tracks, with their references."""
    ev, t = scene.evaluation_tracks(), scene.tracks
    k = prior.shape[-1]
    e = np.asarray(transition_counts(grid, ev.x, ev.y, ev.motion_angle, k))
    held = scores_from_counts(prior, e, len(ev))
    own = scores_from_counts(np.asarray(floor_field(e)), e, len(ev))
    paper = score_report(prior, grid, t.x, t.y, t.motion_angle)
    everyone = np.asarray(transition_counts(grid, t.x, t.y, t.motion_angle, k))
    upper = scores_from_counts(np.asarray(floor_field(everyone)), everyone, len(t))
    uniform_log = float(np.log(1.0 / k))
    return {
        "log": held.log_score,
        "log_percent": percent_of_range(held.log_score, uniform_log, own.log_score),
        "own_ff_log": own.log_score,
        "L": paper.likelihood,
        "percent": percent_of_range(paper.likelihood, 1.0 / k, upper.likelihood),
        "upper_bound": upper.likelihood,
    }


def score(run: RunDir, data_root: Path, progress: bool = True) -> dict:
    """Per scene and m/px at n = 0: "log", "log_percent", "L", "percent"; per scene "own_ff_log" and
    "upper_bound"; per m/px "mean_log_percent" and "mean_percent" over `pretrained.SCORED_SCENES`."""
    cpu: Settings = preset("cpu")
    settings = run.settings_for_priors(cpu)
    fields = ("log", "log_percent", "L", "percent")
    record: dict = {key: {} for key in (*fields, "own_ff_log", "upper_bound")}
    loaded = {name: registry.load_scene(name, data_root) for name in pretrained.SCORED_SCENES}  # all, before work
    for name, scene in loaded.items():
        grid = scene.grid(settings.grid_resolution)
        for key in fields:
            record[key][name] = {}
        for resolution, folder in run.prior_dirs().items():
            pm = prior_map_from_checkpoint(
                folder, scene.occupancy, grid, resolution, progress=progress, unknown=scene.entry.unknown
            )
            row = _scene_scores(scene, np.asarray(pm.prior), grid)
            for key in fields:
                record[key][name][f"{resolution:g}"] = row[key]
            record["own_ff_log"][name], record["upper_bound"][name] = row["own_ff_log"], row["upper_bound"]
        record["L"][name]["uniform"] = 1.0 / settings.net.k
        record["log"][name]["uniform"] = float(np.log(1.0 / settings.net.k))
    scenes = pretrained.SCORED_SCENES
    resolutions = [f"{r:g}" for r in run.resolutions()]
    means = {
        f"mean_{key}": {r: float(np.mean([record[key][s][r] for s in scenes])) for r in resolutions}
        for key in ("log_percent", "percent")
    }
    return (
        record
        | means
        | {
            "scenes": list(scenes),
            "n": 0,
            "split": {s: registry.entry(s).split for s in scenes},
            "data_root": str(data_root),
            "min_speed": {s: registry.entry(s).min_speed for s in scenes},
            "missing": "uniform",
            "git_commit": pipeline.git_commit(),
        }
    )


def record_in_manifest(name: str, scores: dict) -> dict:
    """Write `scores` into the installed manifest's entry of set `name` and choose the default again."""
    manifest = pretrained.read_manifest()
    sets = manifest["sets"]
    if name not in sets:
        raise ConfigError(f"manifest: no shipped set {name!r} to record scores for; shipped: {', '.join(sets)}")
    sets[name] = sets[name] | {"scores": {k: scores[k] for k in pretrained.SCORE_FIELDS if k in scores}}
    manifest |= {"sets": sets, "default": pretrained.default_entry(sets, manifest.get("default"))}
    with atomic_path(pretrained.root() / pretrained.MANIFEST) as tmp:
        tmp.write_text(json.dumps(manifest, indent=1) + "\n")
    return manifest


def run(config: Config, workdir: Path) -> dict:
    """Score the priors and write `workdir`/transfer_scores.json (and, with `manifest`, the manifest); the record."""
    if config.priors is None or config.data_root is None:
        raise ConfigError(
            "priors and data_root are required: --set priors=RUN_OR_pretrained:NAME --set data_root=../shared/data"
        )
    if config.manifest and not config.priors.startswith(pretrained.PREFIX):
        raise ConfigError(f"manifest: only for a shipped set (priors={pretrained.PREFIX}NAME), got {config.priors}")
    source = run_dir(config.priors, "priors")
    seen = sorted(source.seen_scenes() & set(pretrained.SCORED_SCENES))
    if seen:
        raise ConfigError(
            f"priors: {config.priors} was trained on {', '.join(seen)}: its scores there would not be on unseen "
            "scenes (its leave-one-out table, experiments.transfer_real, is)"
        )
    record: dict = score(source, Path(config.data_root), config.progress) | {"priors": str(config.priors)}
    out = RunDir(workdir)
    path = out.write_json(out.path / SCORES, record)
    for scene in record["scenes"]:
        print(
            f"{scene:>6}: "
            + ", ".join(
                f"{r} m/px log {record['log'][scene][r]:.3f} nats/obs ({record['log_percent'][scene][r]:.1f} %), "
                f"L {record['L'][scene][r]:.4f} ({record['percent'][scene][r]:.1f} %)"
                for r in record["mean_log_percent"]
            )
        )
    print(
        "  mean: "
        + ", ".join(
            f"{r} m/px log {p:.1f} %, L {record['mean_percent'][r]:.1f} %"
            for r, p in record["mean_log_percent"].items()
        )
    )
    print(f"written to {path}")
    if config.manifest:
        manifest = record_in_manifest(config.priors.removeprefix(pretrained.PREFIX), record)
        print(f"recorded in {pretrained.root() / pretrained.MANIFEST}; default: {manifest['default']['why']}")
    return record
