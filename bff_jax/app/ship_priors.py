"""Copy a train_atc run's best networks into the package as its pretrained priors.

Copies settings.json, curves_atc.json, table1.md, fig3.png and, per
resolution, history.json, history.csv, loss.png and the best checkpoint
only (runs in the checkpoint layout of bff_jax 0.1 are converted on the way), and
replaces what was there only once the copy is whole.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from bff_jax.app.rundir import RunDir, pretrained
from bff_jax.prior import checkpoints
from bff_jax.prior.train import convert_legacy

RUN_FILES = ("settings.json", "curves_atc.json", "table1.md", "fig3.png")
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


def run(run_dir: RunDir, target: RunDir | None = None) -> Path:
    """Ship `run_dir` as `target` (default: the package's pretrained priors); returns the target folder."""
    target = target or pretrained()
    if not run_dir.has_trained_priors():
        raise ValueError(f"{run_dir.path} is not a complete train_atc run")
    staging = Path(tempfile.mkdtemp(prefix=".pretrained-", dir=target.path.parent))
    try:
        for name in RUN_FILES:
            shutil.copy2(run_dir.path / name, staging / name)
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
