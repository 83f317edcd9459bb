"""Training the prior network: a pure jitted train step, epochs, validation, orbax checkpoints."""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import functools
import io
import json
import logging
from pathlib import Path
from typing import Any

import flax
import jax
import jax.numpy as jnp
import numpy as np
import optax
import orbax.checkpoint as ocp
from tqdm.auto import tqdm

from bff_jax._io import atomic_path
from bff_jax.augment import augment
from bff_jax.nets import FCDenseNet, NetConfig, centre_output, init_variables
from bff_jax.parallel import Mesh, batch_sharding, check_divisible, replicated
from bff_jax.plots import loss_figure, save_figure


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings; the defaults are the paper's (120 epochs, Adam 1e-3, batch 32, MSE).

    centre_only trains through the cropped up path (`FCDenseNet(centre_only=True)`):
    the loss and gradients are those of the centre pixel as before, but batch
    statistics come from the cropped regions instead of whole windows.
    """

    epochs: int = 120
    batch_size: int = 32
    learning_rate: float = 1e-3
    seed: int = 0
    augment: bool = True
    eval_batch: int = 256
    keep_last: int = 3
    centre_only: bool = False

    def __post_init__(self):
        if self.epochs < 1 or self.batch_size < 1 or self.eval_batch < 1 or self.keep_last < 1:
            raise ValueError("TrainConfig: epochs, batch_size, eval_batch and keep_last must be positive")
        if not self.learning_rate > 0:
            raise ValueError(f"TrainConfig: learning_rate must be positive, got {self.learning_rate}")


@flax.struct.dataclass
class TrainState:
    """Everything that changes during training, as one pytree."""

    step: jax.Array
    params: Any
    batch_stats: Any
    opt_state: Any
    rng: jax.Array  # raw key data (uint32), so the state checkpoints as plain arrays


def optimizer(config: TrainConfig) -> optax.GradientTransformation:
    return optax.adam(config.learning_rate)


@functools.partial(jax.jit, static_argnums=(0, 1))
def create_state(net: NetConfig, config: TrainConfig) -> TrainState:
    """The initial state for a seed, compiled (initialising op by op is slow)."""
    init_key, rng = jax.random.split(jax.random.key(config.seed))
    variables = init_variables(net, init_key)
    params = variables["params"]
    return TrainState(
        step=jnp.zeros((), jnp.int32),
        params=params,
        batch_stats=variables["batch_stats"],
        opt_state=optimizer(config).init(params),
        rng=jax.random.key_data(rng),
    )


def make_train_step(net: NetConfig, config: TrainConfig):
    """A pure `train_step(state, windows, targets) -> (state, metrics)`; jit it at the call site.

    windows (B, w, w, 1), targets (B, k). Augmentation and dropout keys come
    from fold_in(state.rng, state.step), so a resumed run replays them.
    """
    model = FCDenseNet(net)
    tx = optimizer(config)

    def train_step(state: TrainState, windows, targets):
        key = jax.random.fold_in(jax.random.wrap_key_data(state.rng), state.step)
        aug_key, dropout_key = jax.random.split(key)
        if config.augment:
            windows, targets = augment(aug_key, windows, targets)

        def loss_fn(params):
            probs, updates = model.apply(
                {"params": params, "batch_stats": state.batch_stats},
                windows,
                train=True,
                centre_only=config.centre_only,
                rngs={"dropout": dropout_key},
                mutable=["batch_stats"],
            )
            if not config.centre_only:
                probs = centre_output(probs, net)
            loss = jnp.mean((probs - targets) ** 2)
            return loss, updates["batch_stats"]

        (loss, batch_stats), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params)
        updates, opt_state = tx.update(grads, state.opt_state, state.params)
        new_state = state.replace(
            step=state.step + 1,
            params=optax.apply_updates(state.params, updates),
            batch_stats=batch_stats,
            opt_state=opt_state,
        )
        return new_state, {"loss": loss}

    return train_step


@functools.lru_cache(maxsize=8)
def jitted_train_step(net: NetConfig, config: TrainConfig, mesh: Mesh | None = None):
    """make_train_step jitted with the state donated, one per configuration and mesh.

    With a mesh (`bff_jax.parallel.data_mesh`), the batch is split over its
    `data` axis and the state replicated. Batch statistics are means over the
    whole (global) batch: XLA inserts the cross-device reductions, so the
    result equals one device's up to float rounding.
    """
    step = make_train_step(net, config)
    if mesh is None:
        return jax.jit(step, donate_argnums=0)
    rep, data = replicated(mesh), batch_sharding(mesh)
    return jax.jit(step, in_shardings=(rep, data, data), out_shardings=(rep, rep), donate_argnums=0)


@functools.lru_cache(maxsize=8)
def jitted_predict(net: NetConfig, mesh: Mesh | None = None):
    """make_predict jitted; with a mesh, windows split over `data` and variables replicated."""
    if mesh is None:
        return jax.jit(make_predict(net))
    return jax.jit(make_predict(net), in_shardings=(replicated(mesh), batch_sharding(mesh)),
                   out_shardings=batch_sharding(mesh))


def batch_placer(mesh: Mesh | None, **batch_sizes: int):
    """A function putting arrays split over the mesh's `data` axis (identity without a mesh).

    Checks that every named batch size divides over the mesh's devices.
    """
    if mesh is None:
        return lambda a: a
    for name, size in batch_sizes.items():
        check_divisible(size, mesh, name)
    sharding = batch_sharding(mesh)
    return lambda a: jax.device_put(a, sharding)


def make_predict(net: NetConfig, centre_only: bool = True):
    """A pure `predict(variables, windows) -> (B, k)` centre-pixel priors in inference mode.

    centre_only (the default) runs the cropped up path; False runs the full
    network and takes its centre pixel (the same numbers, slower).
    """
    model = FCDenseNet(net)

    def predict(variables, windows):
        if centre_only:
            return model.apply(variables, windows, train=False, centre_only=True)
        return centre_output(model.apply(variables, windows, train=False), net)

    return predict


def batched(fn, inputs: np.ndarray, batch: int, progress: str | None = None) -> np.ndarray:
    """Apply fn to fixed-size batches (the last one padded), so fn compiles once."""
    n = inputs.shape[0]
    outputs = []
    steps = range(0, n, batch)
    for start in tqdm(steps, desc=progress, unit="batch", leave=False, disable=progress is None):
        chunk = inputs[start : start + batch]
        pad = batch - chunk.shape[0]
        if pad:
            chunk = np.concatenate([chunk, np.zeros((pad, *chunk.shape[1:]), chunk.dtype)])
        outputs.append(np.asarray(fn(chunk))[: batch - pad])
    return np.concatenate(outputs) if outputs else np.zeros((0,))


def variables_of(state: TrainState) -> dict:
    return {"params": state.params, "batch_stats": state.batch_stats}


def evaluate_loss(predict, variables, windows, targets, batch: int) -> float:
    """Mean squared error of the centre priors against targets, inference mode."""
    preds = batched(lambda w: predict(variables, w), windows, batch)
    return float(np.mean((preds - targets) ** 2))


class Checkpoints:
    """The last few checkpoints and the best by validation loss, under one run folder.

    Each checkpoint holds the TrainState pytree (params, batch stats, optimizer
    state, step, PRNG key data) and, as JSON, the epoch, network and training
    configuration and the loss history. orbax writes each to a temporary
    folder and renames it when complete, so an interrupted save is never listed.
    """

    def __init__(self, directory: str | Path, keep_last: int = 3):
        self.directory = Path(directory).absolute()
        opts = dict(enable_async_checkpointing=False, cleanup_tmp_directories=True)
        self.last = ocp.CheckpointManager(self.directory / "last", options=ocp.CheckpointManagerOptions(max_to_keep=keep_last, **opts))
        self.best = ocp.CheckpointManager(self.directory / "best", options=ocp.CheckpointManagerOptions(max_to_keep=1, **opts))

    def save(self, epoch: int, state: TrainState, meta: dict, is_best: bool):
        args = ocp.args.Composite(state=ocp.args.StandardSave(state), meta=ocp.args.JsonSave(meta))
        self.last.save(epoch, args=args, force=True)
        if is_best:
            self.best.save(epoch, args=args, force=True)
        self.last.wait_until_finished()
        self.best.wait_until_finished()

    def latest_epoch(self) -> int | None:
        return self.last.latest_step()

    def close(self):
        self.last.close()
        self.best.close()


def read_meta(manager: ocp.CheckpointManager, step: int) -> dict:
    return manager.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))["meta"]


def check_config(meta: dict, net: NetConfig, where: str):
    saved = meta.get("net")
    if saved != net.to_dict():
        diff = {k: (saved.get(k), v) for k, v in net.to_dict().items() if saved is None or saved.get(k) != v}
        raise ValueError(
            f"{where}: checkpoint was made for a different network configuration; "
            "differing fields (checkpoint, requested): " + ", ".join(f"{k}={a!r} vs {b!r}" for k, (a, b) in diff.items())
        )


def restore_state(manager: ocp.CheckpointManager, step: int, net: NetConfig, config: TrainConfig) -> tuple[TrainState, dict]:
    meta = read_meta(manager, step)
    check_config(meta, net, str(manager.directory / str(step)))
    target = jax.eval_shape(lambda: create_state(net, config))
    restored = manager.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(target), meta=ocp.args.JsonRestore()))
    return restored["state"], restored["meta"]


@dataclasses.dataclass
class FitResult:
    state: TrainState
    history: list[dict]
    best_epoch: int
    run_dir: Path


def fit(
    net: NetConfig,
    config: TrainConfig,
    train_data: tuple[np.ndarray, np.ndarray],
    val_data: tuple[np.ndarray, np.ndarray] | None,
    run_dir: str | Path,
    resume: bool = True,
    progress: bool = True,
    stop_after_epochs: int | None = None,
    desc: str | None = None,
    mesh: Mesh | None = None,
) -> FitResult:
    """Train for config.epochs, checkpointing every epoch; resumes from the last checkpoint.

    Args:
      net, config: the network and optimisation settings.
      train_data: windows (n, w, w, 1) and targets (n, k).
      val_data: the same for validation, or None to validate on train_data.
      run_dir: folder for checkpoints/, history.json, history.csv, loss.png.
      resume: continue from run_dir's last checkpoint if there is one.
      stop_after_epochs: return after this many epochs of this call (to test resuming).
      desc: label of the progress bar (one bar over all steps, with the time left).
      mesh: a `bff_jax.parallel.data_mesh()` to train data-parallel over its
        devices (batch_size and eval_batch must divide over them); the
        results equal one device's to float rounding.

    Each epoch shuffles with fold_in(key, epoch) and drops the last partial
    batch; the result is deterministic given the seed.
    """
    windows, targets = (np.asarray(a, np.float32) for a in train_data)
    _check_data(windows, targets, net, "train_data")
    if val_data is None:
        val_data = (windows, targets)
    val_windows, val_targets = (np.asarray(a, np.float32) for a in val_data)
    _check_data(val_windows, val_targets, net, "val_data")
    run_dir = Path(run_dir)
    ckpt = Checkpoints(run_dir / "checkpoints", config.keep_last)
    try:
        state, history, start = create_state(net, config), [], 0
        latest = ckpt.latest_epoch() if resume else None
        if latest is not None:
            state, meta = restore_state(ckpt.last, latest, net, config)
            saved = dataclasses.asdict(TrainConfig()) | meta["train"] | {"epochs": config.epochs}
            if saved != dataclasses.asdict(config):
                raise ValueError(f"{run_dir}: checkpoint was made with other training settings {meta['train']}")
            history, start = meta["history"], latest
        step_fn = jitted_train_step(net, config, mesh)
        predict = jitted_predict(net, mesh)
        batch = min(config.batch_size, windows.shape[0])
        put = batch_placer(mesh, batch_size=batch, eval_batch=config.eval_batch)
        if mesh is not None:
            state = jax.device_put(state, replicated(mesh))
        steps = windows.shape[0] // batch
        shuffle_key = jax.random.fold_in(jax.random.key(config.seed), 1)
        best = min((h["val_loss"] for h in history), default=np.inf)
        end = config.epochs if stop_after_epochs is None else min(config.epochs, start + stop_after_epochs)
        bar = tqdm(total=(end - start) * steps, desc=desc or "training", unit="step", disable=not progress)
        for epoch in range(start, end):
            order = np.asarray(jax.random.permutation(jax.random.fold_in(shuffle_key, epoch), windows.shape[0]))
            losses = []
            for i in range(steps):
                idx = order[i * batch : (i + 1) * batch]
                state, metrics = step_fn(state, put(windows[idx]), put(targets[idx]))
                losses.append(float(metrics["loss"]))
                bar.set_postfix(epoch=f"{epoch + 1}/{config.epochs}", loss=f"{np.mean(losses):.5f}", refresh=False)
                bar.update()
            val = evaluate_loss(lambda v, w: predict(v, put(w)), variables_of(state), val_windows, val_targets,
                                config.eval_batch)
            history.append({"epoch": epoch + 1, "train_loss": float(np.mean(losses)), "val_loss": val, "step": int(state.step)})
            meta = {"epoch": epoch + 1, "net": net.to_dict(), "train": dataclasses.asdict(config), "history": history}
            ckpt.save(epoch + 1, state, meta, is_best=val < best)
            best = min(best, val)
            write_history(history, run_dir)
            bar.set_postfix(epoch=f"{epoch + 1}/{config.epochs}", loss=f"{history[-1]['train_loss']:.5f}", val=f"{val:.5f}")
        bar.close()
        best_epoch = min(history, key=lambda h: h["val_loss"])["epoch"] if history else 0
        return FitResult(state, history, best_epoch, run_dir)
    finally:
        ckpt.close()


def _check_data(windows, targets, net: NetConfig, name: str):
    if windows.ndim != 4 or windows.shape[1:] != (net.window, net.window, 1):
        raise ValueError(f"{name}: windows must be (n, {net.window}, {net.window}, 1), got {windows.shape}")
    if targets.shape != (windows.shape[0], net.k):
        raise ValueError(f"{name}: targets must be ({windows.shape[0]}, {net.k}), got {targets.shape}")
    if windows.shape[0] == 0:
        raise ValueError(f"{name}: no training pairs")


def write_history(history: list[dict], run_dir: Path):
    """history.json, history.csv and loss.png, each written atomically."""
    with atomic_path(run_dir / "history.json") as tmp:
        tmp.write_text(json.dumps(history, indent=1))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(history[0]))
    writer.writeheader()
    writer.writerows(history)
    with atomic_path(run_dir / "history.csv") as tmp:
        tmp.write_text(buf.getvalue())
    save_figure(loss_figure(history), run_dir / "loss.png")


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


def load_variables(checkpoint_dir: str | Path, net: NetConfig | None = None, which: str = "best") -> tuple[NetConfig, dict, dict]:
    """(network config, {'params', 'batch_stats'}, metadata) from a run's checkpoints.

    Args:
      checkpoint_dir: a run folder, its checkpoints/ folder, or checkpoints/best or /last.
      net: if given, the checkpoint must match it (clear error otherwise).
      which: "best" or "last" when a run or checkpoints folder is given.
    """
    path = Path(checkpoint_dir).absolute()
    if (path / "checkpoints").is_dir():
        path = path / "checkpoints"
    if (path / which).is_dir():
        path = path / which
    if not path.is_dir():
        raise ValueError(f"{checkpoint_dir}: no checkpoint folder")
    with _quiet_absl():
        manager = ocp.CheckpointManager(path, options=ocp.CheckpointManagerOptions(read_only=True))
    try:
        step = manager.latest_step()
        if step is None:
            raise ValueError(f"{path}: holds no complete checkpoint")
        meta = read_meta(manager, step)
        saved = NetConfig.from_dict(meta["net"])
        if net is not None:
            check_config(meta, net, str(path / str(step)))
        train_cfg = TrainConfig(**meta["train"])
        target = jax.eval_shape(lambda: create_state(saved, train_cfg))
        state = manager.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(target)))["state"]
    finally:
        manager.close()
    return saved, variables_of(state), meta | {"checkpoint": str(path / str(step))}
