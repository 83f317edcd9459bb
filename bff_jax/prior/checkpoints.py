"""Checkpoints of a training run: one orbax manager keeping the last few epochs and the best.

Layout (bff_jax 0.2): `<run>/checkpoints/<epoch>/` with the items
`variables` ({'params', 'batch_stats'}), `train` ({'step', 'opt_state',
'rng'}) and `meta` (JSON: epoch, network and training configuration, loss
history, and `variables_sha256`, the digest of the variables checked on
restore), and the validation loss as the checkpoint's metric (orbax keeps
it as a `metrics` item). Inference restores `variables` alone, so it needs
neither the optimizer nor optax.

Runs of bff_jax 0.1 kept two managers, `checkpoints/last/<epoch>/` and
`checkpoints/best/<epoch>/`, each holding the whole training state as one
item `state` (the "legacy" layout); their networks still load
(`inference.load_variables`), `train.convert_legacy` converts them, but
training does not resume from them (`LegacyLayoutError`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
from pathlib import Path
from typing import Any, Literal

import jax
import numpy as np
import orbax.checkpoint as ocp
from orbax.checkpoint import checkpoint_managers as policies

from bff_jax.errors import ConfigError, FormatError, InputError
from bff_jax.prior import models
from bff_jax.prior.nets import NetConfig

Which = Literal["best", "latest"]
METRIC = "val_loss"
DIGEST = "variables_sha256"
# The digest of the network configuration together with the variables: the arrays were made by this network.
NETWORK_DIGEST = "network_sha256"
LEGACY_FOLDERS = ("best", "last")


class LegacyLayoutError(FormatError):
    """A run folder in the checkpoint layout of bff_jax 0.1."""


def _metric(metrics) -> float:
    """The validation loss a checkpoint was saved with; +inf (never the best) if its metrics are missing or bad."""
    try:
        return float(metrics[METRIC])
    except (KeyError, TypeError, ValueError):
        return math.inf


def variables_digest(variables) -> str:
    """SHA-256 of a variables tree: every leaf's path, dtype, shape and bytes.

    Stored in each checkpoint's metadata and checked on restore, so damaged
    array data is an error rather than a quietly different network (orbax's
    array files carry no checksum of their own).
    """
    h = hashlib.sha256()
    for path, leaf in jax.tree_util.tree_leaves_with_path(variables):
        a = np.ascontiguousarray(np.asarray(leaf))
        h.update(f"{jax.tree_util.keystr(path)}|{a.dtype}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def manager(directory: str | Path, keep_last: int = 3, read_only: bool = False) -> ocp.CheckpointManager:
    """The run's checkpoint manager: keeps the `keep_last` latest epochs and the one with the lowest val_loss.

    Saves are synchronous and atomic: orbax writes each checkpoint to a
    temporary folder and renames it when complete, so an interrupted save is
    never listed.
    """
    directory = Path(directory).absolute()
    with _quiet_absl():  # orbax logs that a read-only manager will neither save nor create folders
        if read_only:
            options = ocp.CheckpointManagerOptions(read_only=True, best_fn=_metric, best_mode="min")
        else:
            keep = policies.AnyPreservationPolicy(
                [policies.LatestN(keep_last), policies.BestN(get_metric_fn=_metric, reverse=True, n=1)]
            )
            options = ocp.CheckpointManagerOptions(
                preservation_policy=keep,
                best_fn=_metric,
                best_mode="min",
                enable_async_checkpointing=False,
                cleanup_tmp_directories=True,
            )
        return ocp.CheckpointManager(directory, options=options)


def network_digest(net: NetConfig, variables_sha256: str) -> str:
    """SHA-256 of a network's architecture (`conv` aside) and of its variables' digest."""
    text = json.dumps(net.architecture(), sort_keys=True) + variables_sha256
    return hashlib.sha256(text.encode()).hexdigest()


def digests(variables, meta: dict) -> dict[str, str]:
    """The meta entries that let a restore check the arrays, and (when `meta` names the network) that they
    are that network's."""
    sha = variables_digest(variables)
    if "net" not in meta:
        return {DIGEST: sha}
    return {DIGEST: sha, NETWORK_DIGEST: network_digest(net_of(meta, "meta"), sha)}


def save(mgr: ocp.CheckpointManager, epoch: int, variables, train_state, meta: dict, val_loss: float) -> None:
    """Write one epoch's checkpoint (and let the policy drop what it no longer keeps), with the variables' digests."""
    args = ocp.args.Composite(
        variables=ocp.args.StandardSave(variables),
        train=ocp.args.StandardSave(train_state),
        meta=ocp.args.JsonSave(meta | digests(variables, meta)),
    )
    mgr.save(epoch, args=args, metrics={METRIC: float(val_loss)}, force=True)
    mgr.wait_until_finished()


def step_of(mgr: ocp.CheckpointManager, which: Which) -> int | None:
    return mgr.best_step() if which == "best" else mgr.latest_step()


def read_meta(mgr: ocp.CheckpointManager, step: int) -> dict:
    """The JSON metadata of one checkpoint; ValueError naming it when unreadable."""
    with unreadable_as_value_error(Path(mgr.directory) / str(step)):
        meta = mgr.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))["meta"]
    if not isinstance(meta, dict) or not isinstance(meta.get("net"), dict):
        raise InputError(f"{Path(mgr.directory) / str(step)}: checkpoint metadata without a network configuration")
    return meta


def net_of(meta: dict, where) -> NetConfig:
    """The NetConfig a checkpoint names; ValueError naming the checkpoint for fields this version does not know."""
    try:
        return models.from_dict(meta["net"], meta.get("model", models.DEFAULT))
    except (TypeError, ValueError) as err:
        raise InputError(f"{where}: {err} (made by another version of bff_jax?)") from None


@contextlib.contextmanager
def unreadable_as_value_error(where):
    """Errors of orbax and TensorStore reading a truncated or corrupted checkpoint, as one ValueError naming it.

    Wraps only calls into orbax, so every error inside is about the files.
    """
    try:
        yield
    except json.JSONDecodeError as err:
        raise InputError(f"{where}: cannot read the checkpoint: its metadata is not valid JSON ({err})") from None
    except Exception as err:  # orbax and TensorStore raise Exception or ValueError, with long specs
        first = str(err).splitlines()[0][:200] if str(err) else type(err).__name__
        raise InputError(f"{where}: cannot read the checkpoint (truncated or corrupted?): {first}") from None


def restore(mgr: ocp.CheckpointManager, step: int, variables_target, train_target=None) -> tuple[Any, Any, dict]:
    """(variables, training state or None, meta) of one checkpoint, restored against the given abstract trees."""
    args = {"variables": ocp.args.StandardRestore(variables_target), "meta": ocp.args.JsonRestore()}
    if train_target is not None:
        args["train"] = ocp.args.StandardRestore(train_target)
    where = Path(mgr.directory) / str(step)
    with unreadable_as_value_error(where):
        restored = mgr.restore(step, args=ocp.args.Composite(**args))
    variables, meta = restored["variables"], restored["meta"]
    check_digest(variables, meta, where)
    return variables, restored.get("train") if train_target is not None else None, meta


def check_digest(variables, meta: dict, where) -> None:
    """InputError naming the checkpoint when its variables differ from the digest saved with them, or the
    network its metadata names is not the one they were saved for (checkpoints written before the digests
    were stored are not checked)."""
    saved = meta.get(DIGEST)
    if saved is None:
        return
    sha = variables_digest(variables)
    if saved != sha:
        raise InputError(
            f"{where}: the checkpoint's arrays do not match the digest saved with them: its files are corrupted"
        )
    if NETWORK_DIGEST in meta and meta[NETWORK_DIGEST] != network_digest(net_of(meta, where), sha):
        raise InputError(
            f"{where}: cannot read the checkpoint: the network its metadata names is not the one its arrays were "
            "saved for (edited metadata?)"
        )


def check_net(meta: dict, net: NetConfig, where: str) -> None:
    """ValueError naming the differing fields unless the checkpoint was made for `net` (`conv` may differ).

    Fields a checkpoint predates (e.g. `scales`) take their defaults, as when it is rebuilt.
    """
    try:
        saved = net_of(meta, where).architecture()
    except (KeyError, TypeError, ValueError):  # not a configuration this version builds: compared as stored
        saved = {k: v for k, v in (meta.get("net") or {}).items() if k != "conv"}
    wanted = net.architecture()
    if saved != wanted:
        defaults = NetConfig().to_dict()
        diff = {
            k: (saved.get(k, defaults.get(k)), wanted.get(k, defaults.get(k)))
            for k in sorted(set(saved) | set(wanted))
            if saved.get(k, defaults.get(k)) != wanted.get(k, defaults.get(k))
        }
        raise ConfigError(
            f"{where}: checkpoint was made for a different network configuration; "
            "differing fields (checkpoint, requested): "
            + ", ".join(f"{k}={a!r} vs {b!r}" for k, (a, b) in diff.items())
        )


def net_for(meta: dict, net: NetConfig | None, where: str) -> NetConfig:
    """The network to rebuild a checkpoint with: the one it names, or `net` (checked to match it, its `conv` kept)."""
    saved = net_of(meta, where)
    if net is None:
        return saved
    check_net(meta, net, where)
    return net


def is_legacy(checkpoints_dir: Path) -> bool:
    return any((checkpoints_dir / name).is_dir() for name in LEGACY_FOLDERS)


def checkpoints_dir(path: str | Path) -> Path:
    """The checkpoints/ folder of a run folder (or the folder itself, or a legacy best/ or last/ folder)."""
    path = Path(path).absolute()
    if (path / "checkpoints").is_dir():
        return path / "checkpoints"
    if path.name in LEGACY_FOLDERS and path.parent.name == "checkpoints":
        return path.parent
    if path.name.isdigit() and (path / "_CHECKPOINT_METADATA").is_file():
        raise InputError(
            f"{path}: is one checkpoint (epoch {path.name}) of a run; give the run folder {path.parent.parent} "
            "(its best checkpoint is used) or its checkpoints/ folder"
        )
    if path.is_dir():
        return path
    raise InputError(f"{path}: no such run or checkpoint folder")


@contextlib.contextmanager
def _quiet_absl():
    """Silence orbax's notices that a read-only manager will not save."""
    logger = logging.getLogger("absl")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


def read_legacy(folder: Path, target_for=None) -> tuple[int, dict, Any]:
    """(epoch, meta, state) of the checkpoint in a legacy `checkpoints/best` or `checkpoints/last` folder.

    The state is restored against `target_for(meta)` (an abstract tree), or
    as saved (nested dicts) when `target_for` is None.
    """
    mgr = manager(folder, read_only=True)
    try:
        epoch = mgr.latest_step()
        if epoch is None:
            raise InputError(f"{folder}: holds no complete checkpoint")
        meta = read_meta(mgr, epoch)
        target = None if target_for is None else target_for(meta)
        with unreadable_as_value_error(folder / str(epoch)):
            state = mgr.restore(epoch, args=ocp.args.Composite(state=ocp.args.StandardRestore(target)))["state"]
    finally:
        mgr.close()
    return epoch, meta, state


def has_checkpoint(run_dir: str | Path) -> bool:
    """Whether a run folder holds at least one complete checkpoint (either layout), without opening it."""
    directory = Path(run_dir) / "checkpoints"
    folders = [directory / name for name in LEGACY_FOLDERS] if is_legacy(directory) else [directory]
    return any(p.is_dir() and p.name.isdigit() for folder in folders if folder.is_dir() for p in folder.iterdir())
