"""Copy a run's best networks into the package as one of its shipped prior sets.

Copies settings.json, table1.md, fig3.png (a corpus run has only the
first) and the curves_*.json and
curves_*.md files (results and provenance only, never the data) and, per
resolution, history.json, history.csv, loss.png and the best checkpoint
only (runs in the checkpoint layout of bff_jax 0.1 are converted on the way), and
replaces what was there only once the copy is whole. A set's
transfer_scores.json is made afterwards by `score_priors`.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from bff_jax.app.rundir import RunDir, pretrained_folder
from bff_jax.prior import checkpoints
from bff_jax.prior.train import convert_legacy

RUN_FILES = ("settings.json", "table1.md", "fig3.png")
RUN_PATTERNS = ("curves_*.json", "curves_*.md")
PRIOR_FILES = ("history.json", "history.csv", "loss.png")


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
        raise ValueError(f"{source}: holds no complete checkpoint")
    shutil.copytree(source / str(epoch), dest / "checkpoints" / str(epoch))
    return epoch


NOTICE = "NOTICE.md"


def notice(settings: dict) -> str | None:
    """What a set trained on real data owes its data: the dataset, its citation and terms (None for other sets).

    Real data is the whole source of a train_atc or real_atc run, or the ATC hours added to a corpus run.
    """
    source = settings.get("data_source", {})
    if source.get("kind") == "corpus":
        source = source.get("atc", {})
        hours = f", hours {source['hours']}" if "hours" in source else ""
        after = ", beside procedurally generated buildings"
    elif source.get("kind") == "real":
        hours = (
            f", hours {source['train_hours']} (validation: the same hours' _test files)"
            if "train_hours" in source
            else ""
        )
        after = ""
    else:
        return None
    if not source:
        return None
    lines = [
        "# Trained on real data",
        "",
        f"These networks were trained on {source.get('dataset', source.get('path'))}{hours}{after}.",
        "Only the trained weights, their training histories and the results are shipped, no data.",
    ]
    if "citation" in source:
        lines += ["", f"Cite the data: {source['citation']}."]
    if "terms" in source:
        lines += ["", f"Terms: {source['terms']}."]
    return "\n".join(lines) + "\n"


def required_files(settings: dict) -> tuple[str, ...]:
    """The run files a finished run has: a corpus run evaluates nothing itself (the transfer table does)."""
    return ("settings.json",) if settings.get("data_source", {}).get("kind") == "corpus" else RUN_FILES


def run(run_dir: RunDir, target: RunDir | None = None) -> Path:
    """Ship `run_dir` as `target` (default: the sim-mall set); returns the target folder."""
    target = target or pretrained_folder("sim-mall")
    if not run_dir.has_trained_priors():
        raise ValueError(f"{run_dir.path} is not a complete run (settings.json and trained priors)")
    missing = [name for name in required_files(run_dir.settings()) if not (run_dir.path / name).is_file()]
    if missing:
        raise ValueError(f"{run_dir.path}: lacks {', '.join(missing)} (has the run finished?)")
    target.path.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".pretrained-", dir=target.path.parent))
    staging.chmod(0o755)  # mkdtemp's 0700 would hide the set from other users of an installation
    try:
        present = [name for name in RUN_FILES if (run_dir.path / name).is_file()]
        names = present + sorted({p.name for pattern in RUN_PATTERNS for p in run_dir.path.glob(pattern)})
        for name in names:
            shutil.copy2(run_dir.path / name, staging / name)
        text = notice(run_dir.settings())
        if text is not None:
            (staging / NOTICE).write_text(text, encoding="utf-8")
        for resolution, prior in run_dir.prior_dirs().items():
            dest = RunDir(staging).prior_dir(resolution)
            dest.mkdir(parents=True)
            for name in PRIOR_FILES:
                shutil.copy2(prior / name, dest / name)
            copy_best(prior, dest)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    if target.path.exists():
        shutil.rmtree(target.path)
    staging.rename(target.path)
    return target.path
