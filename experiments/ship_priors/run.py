"""Copy a run's best networks into the package as one of its shipped prior sets, and record it in the manifest.

Copies settings.json and, per resolution, history.json and the best
checkpoint only (runs in the checkpoint layout of bff_jax 0.1 are converted
on the way); a set trained on real data gets a NOTICE.md naming the data,
its citation and terms. Never the data, and no results or figures: those
belong to the experiment that made the run. The set replaces what was there
only once the copy is whole; then its manifest entry (training data, terms,
validation losses and the scores of `score_priors`) is written and the
default set chosen again (`bff_jax.pretrained.choose_default`).
"""

from __future__ import annotations

import json
import re
import shutil
import tempfile
from pathlib import Path

from bff_jax import pretrained
from bff_jax._files import atomic_path, read_json
from bff_jax.calibration import CALIBRATION_FILE, read_calibration
from bff_jax.errors import ConfigError
from bff_jax.prior import checkpoints
from bff_jax.prior.train import convert_legacy
from experiments.common.rundir import RunDir, run_dir
from experiments.ship_priors.config import Config
from experiments.ship_priors.notice import notice, training_data

NOTICE = "NOTICE.md"


def copy_best(prior_dir: Path, dest: Path) -> int:
    """The best checkpoint of one trained network into dest/checkpoints/; returns its epoch."""
    source = prior_dir / "checkpoints"
    if checkpoints.is_legacy(source):
        return convert_legacy(prior_dir, dest)
    mgr = checkpoints.manager(source, read_only=True)
    try:
        epoch = mgr.best_step()
    finally:
        mgr.close()
    if epoch is None:
        raise ConfigError(f"{source}: holds no complete checkpoint")
    shutil.copytree(source / str(epoch), dest / "checkpoints" / str(epoch))
    return epoch


def validation(folder: Path) -> dict:
    """The best validation loss of a trained network, its epoch and the epochs trained."""
    path = folder / "history.json"
    history = read_json(path, "a training history")
    epochs = [h for h in history if isinstance(h, dict)] if isinstance(history, list) else []
    if (
        not epochs
        or len(epochs) != len(history)
        or any(not isinstance(h.get("val_loss"), (int, float)) or not isinstance(h.get("epoch"), int) for h in epochs)
    ):
        raise ConfigError(f"{path}: not a training history (a list of epochs, each with its epoch and val_loss)")
    best = min(epochs, key=lambda h: h["val_loss"])
    return {"val_loss": best["val_loss"], "epoch": best["epoch"], "epochs": len(epochs)}


def manifest_entry(name: str, settings: dict, folders: dict[float, Path], description: str, scores: dict) -> dict:
    """The manifest's record of a set: what it is, what it learnt from and how well it does."""
    missing = [key for key in ("preset", "net") if key not in settings]
    if missing or not isinstance(settings["net"], dict):
        raise ConfigError(f"settings.json: lacks {', '.join(missing) or 'net as an object'}")
    kept = pretrained.SCORE_FIELDS
    return {
        "folder": name,
        "description": description,
        "preset": settings["preset"],
        "training_data": training_data(settings.get("data_source", {}))
        | ({"start": settings["start"]} if settings.get("start") else {}),
        "resolutions": sorted(folders),
        "scales": settings["net"].get("scales", [1]),
        "inputs": settings["net"].get("inputs", ["occupancy"]),
        "concentration_head": settings["net"].get("concentration_head", False),
        "validation": {f"{r:g}": validation(f) for r, f in folders.items()},
        "calibration": {f"{r:g}": c for r, f in folders.items() if (c := read_calibration(f))},
        "scores": {k: scores[k] for k in kept if k in scores},
    }


def stage(run_dir: RunDir, staging: Path) -> None:
    """Copy what a set ships of `run_dir` into the empty folder `staging`."""
    shutil.copy2(run_dir.settings_file, staging / run_dir.settings_file.name)
    text = notice(run_dir.settings())
    if text is not None:
        (staging / NOTICE).write_text(text, encoding="utf-8")
    for resolution, prior in run_dir.prior_dirs().items():
        dest = RunDir(staging).prior_dir(resolution)
        dest.mkdir(parents=True)
        shutil.copy2(prior / "history.json", dest / "history.json")
        if (prior / CALIBRATION_FILE).is_file():
            shutil.copy2(prior / CALIBRATION_FILE, dest / CALIBRATION_FILE)
        copy_best(prior, dest)


def run(config: Config, workdir: Path) -> dict:
    """Ship `config.run` as set `config.name`; returns the manifest written."""
    if config.run is None:
        raise ConfigError("run is required: the run folder to ship (--set run=runs/train_atc)")
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", config.name):
        raise ConfigError(f"name: a set's name is letters, digits, '.', '_' and '-', got {config.name!r:.60}")
    base = Path(config.root) if config.root else pretrained.root()
    if base.exists() and not base.is_dir():
        raise ConfigError(f"root: {base} is a file, not a folder of prior sets")
    loo = leave_one_out(Path(config.leave_one_out)) if config.leave_one_out else None  # before anything changes
    source = RunDir(Path(config.run))
    if not source.has_trained_priors():
        raise ConfigError(f"{source.path} is not a complete run (settings.json and trained priors)")
    scores = _scores(config, source)
    manifest = _manifest(base)
    description = config.description or manifest["sets"].get(config.name, {}).get("description")
    if not description:
        raise ConfigError(f"description: a new set ({config.name}) needs one line on what it is")
    try:
        entry = manifest_entry(config.name, source.settings(), source.prior_dirs(), description, scores)
    except ConfigError as err:
        raise ConfigError(f"run {source.path}: {err}") from None
    if loo is not None:
        entry["leave_one_out"] = loo
    sets = manifest["sets"] | {config.name: entry}
    default = fixed_default(config.name, entry) if config.default else manifest.get("default")
    manifest = manifest | {"sets": sets, "default": pretrained.default_entry(sets, default)}
    target = base / config.name
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".pretrained-", dir=target.parent))
    staging.chmod(0o755)  # mkdtemp's 0700 would hide the set from other users of an installation
    try:
        stage(source, staging)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    if target.exists():
        shutil.rmtree(target)
    staging.rename(target)
    with atomic_path(base / pretrained.MANIFEST) as tmp:
        tmp.write_text(json.dumps(manifest, indent=1) + "\n")
    size = sum(p.stat().st_size for p in target.rglob("*") if p.is_file())
    RunDir(workdir).write_json(Path(workdir) / "shipped.json", entry)
    print(f"shipped {source.path} to {target} ({size / 1e6:.1f} MB); default: {manifest['default']['why']}")
    return manifest


def fixed_default(name: str, entry: dict) -> dict:
    """A manifest `default` that names the set at its largest resolution, fixed."""
    return {
        "set": name,
        "resolution": max(entry["resolutions"]),
        "fixed": True,
        "why": f"fixed by hand: {entry['description']}",
    }


# What a set records of a transfer_real table.json.
LEAVE_ONE_OUT_FIELDS = ("rows", "summary", "weights_all", "rules", "compute", "git_commit")


def leave_one_out(path: Path) -> dict:
    """The fields of a transfer_real table.json the manifest keeps; ConfigError naming a missing file."""
    if not path.is_file():
        raise ConfigError(f"leave_one_out: {path}: no such file (experiments.transfer_real writes table.json)")
    record = read_json(path, "a transfer_real table.json")
    if not isinstance(record, dict):
        raise ConfigError(f"leave_one_out: {path}: not a transfer_real table (a JSON object)")
    return {"table": str(path)} | {k: record[k] for k in LEAVE_ONE_OUT_FIELDS if k in record}


def _manifest(base: Path) -> dict:
    """The manifest under `base`; a new, empty one where a folder has none yet."""
    if not (base / pretrained.MANIFEST).is_file() and base != pretrained.root():
        return {"schema": pretrained.SCHEMA, "sets": {}}
    return pretrained.read_manifest(base / pretrained.MANIFEST)


def _scores(config: Config, source: RunDir) -> dict:
    """The transfer scores to record: config.scores, else the run's own transfer_scores.json, else none."""
    path = Path(config.scores) if config.scores else source.path / "transfer_scores.json"
    if not path.is_file():
        if config.scores:
            raise ConfigError(f"scores: {path}: no such file (score_priors writes it)")
        why = "its leave-one-out table is its score" if config.leave_one_out else "it cannot be chosen the default"
        print(f"ship_priors: {path} not found: the set is shipped without score_priors' scores ({why})")
        return {}
    scores = read_json(path, "score_priors' scores")
    if not isinstance(scores, dict):
        raise ConfigError(f"scores: {path}: not score_priors' scores (a JSON object)")
    scored = scores.get("priors")
    try:
        same = isinstance(scored, str) and run_dir(scored).path.resolve() == source.path.resolve()
    except ConfigError:
        same = False
    if not same:
        raise ConfigError(f"scores: {path}: scores priors {scored!r:.80}, not the run shipped ({source.path})")
    want = {f"{r:g}" for r in source.resolutions()}
    for key in (k for k in pretrained.SCORE_FIELDS if k.startswith("mean_")):  # keyed by resolution
        if isinstance(scores.get(key), dict) and set(scores[key]) != want:
            raise ConfigError(
                f"scores: {path}: {key} scores resolutions {', '.join(sorted(scores[key]))}, the run has "
                f"{', '.join(sorted(want))}"
            )
    return scores
