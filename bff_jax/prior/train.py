"""Training the prior network: a pure jitted train step, epochs, validation, checkpoints every epoch."""

from __future__ import annotations

import csv
import dataclasses
import functools
import io
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal, get_args

import flax
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.scipy.special import xlogy
from tqdm.auto import tqdm

from bff_jax._checks import real_array
from bff_jax._files import atomic_path
from bff_jax.alpha import dirichlet_multinomial_log_marginals
from bff_jax.defaults import MAX_ALPHA
from bff_jax.errors import ConfigError, InputError
from bff_jax.parallel import Mesh, batch_placer, batch_sharding, replicated
from bff_jax.prior import checkpoints, models
from bff_jax.prior.augment import augment
from bff_jax.prior.inference import batched, jitted_predict
from bff_jax.prior.nets import NetConfig, centre_output, split_output

Loss = Literal["mse", "kl", "dm"]
LOSSES: tuple[str, ...] = get_args(Loss)
KL_FLOOR = 1e-7  # predicted probabilities are floored here inside the KL's log
MAX_LEARNING_RATE = 1.0  # Adam moves each parameter about this much a step: more only diverges


def centre_loss(probs, targets, kind: str, concentration=5.0):
    """Mean over the batch of the per-window loss of priors (B, k) against targets (B, k).

    targets are floor-field distributions for "mse" and "kl", and counts
    for "dm": minus the Dirichlet-multinomial log probability of the cell's
    observations under concentration * prior, per observation (the mean
    log score of the cell's posterior as its observations arrive);
    concentration is a number or (B,), each window's own (a concentration head's).
    """
    if kind not in LOSSES:
        raise InputError(f"kind: one of {', '.join(LOSSES)}, got {kind!r:.40}")
    floored = jnp.maximum(probs, KL_FLOOR)
    if kind == "kl":
        return jnp.mean(jnp.sum(xlogy(targets, targets) - xlogy(targets, floored), -1))
    if kind == "dm":
        floored = floored / jnp.sum(floored, -1, keepdims=True)
        n = jnp.maximum(jnp.sum(targets, -1), 1.0)
        return -jnp.mean(dirichlet_multinomial_log_marginals(floored, targets, concentration) / n)
    return jnp.mean((probs - targets) ** 2)


def validation_loss(preds: np.ndarray, targets: np.ndarray, kind: str, concentration) -> float:
    """The validation number of a run: MSE against floor-field targets, or for "dm" the DM loss on counts.

    preds are (n, k) priors, or (n, k + 1) with each window's concentration last (a concentration head's:
    it replaces `concentration`).
    """
    preds, targets = real_array(preds, "preds"), real_array(targets, "targets")
    if preds.ndim != 2 or targets.ndim != 2 or preds.shape[0] != targets.shape[0]:
        raise InputError(f"preds (n, k) or (n, k + 1) and targets (n, k): got {preds.shape} and {targets.shape}")
    if preds.shape[-1] == targets.shape[-1] + 1:
        preds, concentration = preds[:, :-1], preds[:, -1]
    if preds.shape != targets.shape:
        raise InputError(f"preds (n, k) or (n, k + 1) and targets (n, k): got {preds.shape} and {targets.shape}")
    if kind not in LOSSES:
        raise InputError(f"kind: one of {', '.join(LOSSES)}, got {kind!r:.40}")
    if kind == "dm":
        return float(centre_loss(jnp.asarray(preds), jnp.asarray(targets), kind, concentration))
    return float(np.mean((preds - targets) ** 2))


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings; the defaults are the paper's (120 epochs, Adam 1e-3, batch 32, MSE).

    Attributes:
      epochs: passes over the training pairs.
      batch_size: pairs per step; the last partial batch of an epoch is dropped.
      learning_rate: Adam's step size.
      seed: initialisation, shuffling, augmentation and dropout all derive from it.
      augment: random flips and quarter turns of each window (and its target).
      eval_batch: windows per validation call.
      keep_last: checkpoints of the latest epochs kept (the best is kept too).
      centre_only: train through the cropped up path (`FCDenseNet(centre_only=True)`);
        the loss and gradients are those of the centre pixel as before, but
        batch statistics come from the cropped regions instead of whole windows.
      loss: "mse" (the paper's: mean squared error of the centre prior
        against the floor-field target), "kl" (KL(target || prior), the
        cross-entropy up to a constant), or "dm" (the Dirichlet-multinomial
        log likelihood of the cell's counts, which `fit` then takes as
        targets). Validation is MSE for "mse" and "kl", the DM loss for "dm".
      concentration: the Dirichlet concentration of the "dm" loss (alpha); a network with a
        concentration head (`NetConfig.concentration_head`) predicts its own instead.
    """

    epochs: int = 120
    batch_size: int = 32
    learning_rate: float = 1e-3
    seed: int = 0
    augment: bool = True
    eval_batch: int = 256
    keep_last: int = 3
    centre_only: bool = False
    loss: Loss = "mse"
    concentration: float = 5.0

    def __post_init__(self):
        for name in ("epochs", "batch_size", "eval_batch", "keep_last", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"TrainConfig: {name} must be an integer, got {value!r}")
        if min(self.epochs, self.batch_size, self.eval_batch, self.keep_last) < 1:
            raise ConfigError("TrainConfig: epochs, batch_size, eval_batch and keep_last must be positive")
        if not 0 <= self.seed < 2**32:
            raise ConfigError(f"TrainConfig: seed must be from 0 to 2^32 - 1 (a PRNG key's), got {self.seed}")
        for name, most in (("batch_size", 65_536), ("eval_batch", 65_536), ("epochs", 1_000_000)):
            if getattr(self, name) > most:
                raise ConfigError(f"TrainConfig: {name} must be at most {most:,}, got {getattr(self, name):,}")
        if self.loss not in LOSSES:
            raise ConfigError(f"TrainConfig: loss must be one of {LOSSES}, got {self.loss!r}")
        for name in ("learning_rate", "concentration"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and 0 < value < float("inf")):
                raise ConfigError(f"TrainConfig: {name} must be a positive number, got {value!r}")
        for name in ("augment", "centre_only"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"TrainConfig: {name} must be true or false, got {getattr(self, name)!r:.40}")
        if self.concentration > MAX_ALPHA:
            raise ConfigError(
                f"TrainConfig: concentration must be at most {MAX_ALPHA:g} (float32 overflows past it), "
                f"got {self.concentration:g}"
            )
        if self.learning_rate > MAX_LEARNING_RATE:
            raise ConfigError(
                f"TrainConfig: learning_rate must be at most {MAX_LEARNING_RATE:g} (Adam's steps are that many "
                f"parameter units; the network diverges), got {self.learning_rate:g}"
            )


@flax.struct.dataclass
class TrainState:
    """Everything that changes during training, as one pytree."""

    step: jax.Array
    params: Any
    batch_stats: Any
    opt_state: Any
    rng: jax.Array  # raw key data (uint32), so the state checkpoints as plain arrays

    @property
    def variables(self) -> dict:
        """{'params', 'batch_stats'}: what inference needs."""
        return {"params": self.params, "batch_stats": self.batch_stats}

    @property
    def optimisation(self) -> dict:
        """{'step', 'opt_state', 'rng'}: the rest, needed only to continue training."""
        return {"step": self.step, "opt_state": self.opt_state, "rng": self.rng}

    @classmethod
    def join(cls, variables: dict, optimisation: dict) -> TrainState:
        return cls(params=variables["params"], batch_stats=variables["batch_stats"], **optimisation)


def optimizer(config: TrainConfig) -> optax.GradientTransformation:
    return optax.adam(config.learning_rate)


@functools.partial(jax.jit, static_argnums=(0, 1))
def create_state(net: NetConfig, config: TrainConfig) -> TrainState:
    """The initial state for a seed, compiled (initialising op by op is slow)."""
    init_key, rng = jax.random.split(jax.random.key(config.seed))
    variables = models.init_variables(net, init_key)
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

    windows (B, w, w, channels), targets (B, k). Augmentation and dropout keys come
    from fold_in(state.rng, state.step), so a resumed run replays them.
    """
    model = models.build(net)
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
            probs, alpha = split_output(probs, net)
            concentration = config.concentration if alpha is None else alpha
            return centre_loss(probs, targets, config.loss, concentration), updates["batch_stats"]

        (loss, batch_stats), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params)
        updates, opt_state = tx.update(grads, state.opt_state, state.params)
        new_state = dataclasses.replace(
            state,
            step=state.step + 1,
            params=optax.apply_updates(state.params, updates),
            batch_stats=batch_stats,
            opt_state=opt_state,
        )
        return new_state, {"loss": loss}

    return train_step


@functools.lru_cache(maxsize=8)
def jitted_train_step(net: NetConfig, config: TrainConfig, mesh: Mesh | None = None):
    """make_train_step jitted with the state donated, one per configuration (`net.conv` included) and mesh.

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


@dataclasses.dataclass
class FitResult:
    state: TrainState
    history: list[dict]
    best_epoch: int
    run_dir: Path


# Training settings that change what a run computes; the others (epochs, eval_batch, keep_last) may differ on resume.
RESUME_FIELDS = ("batch_size", "learning_rate", "seed", "augment", "centre_only", "loss", "concentration")


def restore_or_init(
    mgr, net: NetConfig, config: TrainConfig, run_dir: Path, resume: bool, init: dict | None = None
) -> tuple[TrainState, list[dict]]:
    """The state and loss history to continue from: the latest checkpoint, or a fresh state.

    A fresh state takes `init`'s {'params', 'batch_stats'} where given (a
    warm start: the optimiser starts afresh); a checkpoint wins over it.

    Refuses (ValueError naming the differing fields) a checkpoint made for
    another network or with other training settings among RESUME_FIELDS,
    and a run folder in the layout of bff_jax 0.1, resumed or not.
    """
    ckpt_dir = run_dir / "checkpoints"
    if checkpoints.is_legacy(ckpt_dir):
        raise checkpoints.LegacyLayoutError(
            f"{ckpt_dir}: made by bff_jax 0.1 (checkpoints/last and checkpoints/best); its networks still "
            "load for prior maps, but training cannot continue in it: train into another folder, or delete it"
        )
    latest = mgr.latest_step() if resume else None
    if latest is None:
        return _fresh_state(net, config, init), []
    meta = checkpoints.read_meta(mgr, latest)
    where = str(ckpt_dir / str(latest))
    checkpoints.check_net(meta, net, where)
    saved = dataclasses.asdict(TrainConfig()) | meta["train"]
    wanted = dataclasses.asdict(config)
    differ = [f"{k}={saved[k]!r} vs {wanted[k]!r}" for k in RESUME_FIELDS if saved[k] != wanted[k]]
    if differ:
        raise ConfigError(
            f"{where}: checkpoint was made with other training settings (checkpoint, requested): " + ", ".join(differ)
        )
    target = jax.eval_shape(lambda: create_state(net, config))
    variables, optimisation, meta = checkpoints.restore(mgr, latest, target.variables, target.optimisation)
    return TrainState.join(variables, optimisation), meta["history"]


def _fresh_state(net: NetConfig, config: TrainConfig, init: dict | None) -> TrainState:
    state = create_state(net, config)
    if init is None:
        return state
    if not isinstance(init, dict):
        raise ConfigError(f"init: {{'params', 'batch_stats'}} of a network, got {type(init).__name__}")
    for part in ("params", "batch_stats"):
        want = jax.tree.map(lambda a: (a.shape, a.dtype), getattr(state, part))
        got = jax.tree.map(lambda a: (np.shape(a), jnp.asarray(a).dtype), init.get(part))
        if want != got:
            raise ConfigError(f"init: its {part} are not those of the network being trained ({models.name_of(net)})")
    # Copies: the train step donates the state's buffers, and `init` may start several runs.
    copy = functools.partial(jnp.array, copy=True)
    return dataclasses.replace(
        state, params=jax.tree.map(copy, init["params"]), batch_stats=jax.tree.map(copy, init["batch_stats"])
    )


def train_epoch(
    step_fn,
    state: TrainState,
    windows: np.ndarray,
    targets: np.ndarray,
    epoch: int,
    config: TrainConfig,
    batch: int,
    put: Callable,
    on_step: Callable[[float], None],
    weights: np.ndarray | None = None,
) -> tuple[TrainState, float]:
    """One pass over the batches of `epoch_order`; returns the state and mean loss."""
    order = epoch_order(config, epoch, windows.shape[0], weights)
    losses = []
    for i in range(windows.shape[0] // batch):
        idx = order[i * batch : (i + 1) * batch]
        state, metrics = step_fn(state, put(windows[idx]), put(targets[idx]))
        losses.append(float(metrics["loss"]))
        on_step(float(np.mean(losses)))
    return state, float(np.mean(losses))


def epoch_order(config: TrainConfig, epoch: int, n: int, weights: np.ndarray | None = None) -> np.ndarray:
    """The pairs one epoch visits, in order (key fold_in(fold_in(seed key, 1), epoch)).

    Without weights a permutation of all n pairs; with (n,) weights, n draws
    with replacement, pair i with probability weights[i] / sum(weights).
    """
    key = jax.random.fold_in(jax.random.fold_in(jax.random.key(config.seed), 1), epoch)
    if weights is None:
        return np.asarray(jax.random.permutation(key, n))
    w = real_array(weights, "weights")
    if w.shape != (n,) or (w < 0).any() or not w.sum() > 0:
        raise InputError(f"weights: ({n},) numbers >= 0, not all 0, one per pair, got shape {w.shape}")
    p = jnp.asarray(w, jnp.float32)
    return np.asarray(jax.random.choice(key, n, (n,), replace=True, p=p / p.sum()))


def eval_model(predict, variables, windows: np.ndarray, targets: np.ndarray, batch: int, config: TrainConfig) -> float:
    """The `validation_loss` of the centre priors, inference mode."""
    preds = batched(lambda w: predict(variables, w), windows, batch)
    return validation_loss(preds, targets, config.loss, config.concentration)


def end_epoch(mgr, run_dir: Path, state: TrainState, history: list[dict], net: NetConfig, config: TrainConfig) -> None:
    """Checkpoint the epoch just finished (the last entry of `history`) and write the history files."""
    last = history[-1]
    meta = {"epoch": last["epoch"], "model": models.name_of(net), "net": net.to_dict()}
    meta |= {"train": dataclasses.asdict(config), "history": history}
    checkpoints.save(mgr, last["epoch"], state.variables, state.optimisation, meta, last["val_loss"])
    write_history(history, run_dir)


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
    weights: np.ndarray | None = None,
    init: dict | None = None,
) -> FitResult:
    """Train for config.epochs, checkpointing every epoch; resumes from the last checkpoint.

    Args:
      net, config: the network and optimisation settings.
      train_data: windows (n, w, w, channels) and targets (n, k): distributions, or counts for the "dm" loss.
      val_data: the same for validation, or None to validate on train_data.
      run_dir: folder for checkpoints/, history.json and history.csv.
      resume: continue from run_dir's latest checkpoint if there is one.
      stop_after_epochs: return after this many epochs of this call (to test resuming).
      desc: label of the progress bar (one bar over all steps, with the time left).
      mesh: a `bff_jax.parallel.data_mesh()` to train data-parallel over its
        devices (batch_size and eval_batch must divide over them); the
        results equal one device's to float rounding.
      weights: (n,) non-negative sampling weights of the training pairs: each
        epoch then draws n pairs with replacement in proportion (e.g.
        `environments.balanced_weights`, so that big buildings do not
        dominate); None visits every pair once per epoch.
      init: {'params', 'batch_stats'} of this network to start from instead
        of the seed's initialisation (e.g. a shipped network, fine-tuned);
        a checkpoint in run_dir wins over it.

    Each epoch shuffles with fold_in(key, epoch) and drops the last partial
    batch; the result is deterministic given the seed.
    """
    windows, targets = (np.asarray(a, np.float32) for a in train_data)
    _check_data(windows, targets, net, "train_data")
    if net.concentration_head and config.loss != "dm":
        raise ConfigError(
            f"loss: a network with a concentration head learns it from the dm loss only, got {config.loss!r}"
        )
    val_windows, val_targets = (windows, targets) if val_data is None else (np.asarray(a, np.float32) for a in val_data)
    _check_data(val_windows, val_targets, net, "val_data")
    for name, t in (("train_data", targets), ("val_data", val_targets)):
        if config.loss == "dm" and not (np.all(t >= 0) and np.all(t == np.rint(t))):
            raise InputError(f"{name}: the dm loss takes counts (whole numbers >= 0) as targets, not distributions")
        if config.loss != "dm" and not (np.all(t >= 0) and np.allclose(t.sum(-1), 1, atol=1e-3)):
            raise InputError(
                f"{name}: the {config.loss} loss takes distributions (rows >= 0 summing to 1) as targets; counts "
                "are the dm loss's"
            )
    weights = None if weights is None else _checked_weights(weights, windows.shape[0])
    run_dir = Path(run_dir)
    mgr = checkpoints.manager(run_dir / "checkpoints", config.keep_last)
    try:
        state, history = restore_or_init(mgr, net, config, run_dir, resume, init)
        start = len(history)
        end = config.epochs if stop_after_epochs is None else min(config.epochs, start + stop_after_epochs)
        data = (windows, targets, val_windows, val_targets)
        state = _run_epochs(
            mgr, run_dir, state, history, net, config, data, weights, mesh, range(start, end), desc, progress
        )
        best_epoch = min(history, key=lambda h: h["val_loss"])["epoch"] if history else 0
        return FitResult(state, history, best_epoch, run_dir)
    finally:
        mgr.close()


def _run_epochs(mgr, run_dir, state, history, net, config, data, weights, mesh, epochs, desc, progress):
    """Train and validate each of `epochs`, appending to `history` and checkpointing; returns the last state.

    `data` is (windows, targets, validation windows, validation targets); one progress bar spans all steps.
    """
    windows, targets, val_windows, val_targets = data
    batch = min(config.batch_size, windows.shape[0])
    bar = tqdm(
        total=len(epochs) * (windows.shape[0] // batch), desc=desc or "training", unit="step", disable=not progress
    )
    step_fn, predict = jitted_train_step(net, config, mesh), jitted_predict(net, mesh)
    put = batch_placer(mesh, batch_size=batch, eval_batch=config.eval_batch)
    if mesh is not None:
        state = jax.device_put(state, replicated(mesh))
    for epoch in epochs:
        on_step = functools.partial(_show_step, bar, f"{epoch + 1}/{config.epochs}")
        state, train_loss = train_epoch(step_fn, state, windows, targets, epoch, config, batch, put, on_step, weights)
        val = eval_model(
            lambda v, w: predict(v, put(w)), state.variables, val_windows, val_targets, config.eval_batch, config
        )
        history.append({"epoch": epoch + 1, "train_loss": train_loss, "val_loss": val, "step": int(state.step)})
        end_epoch(mgr, run_dir, state, history, net, config)
        bar.set_postfix(epoch=f"{epoch + 1}/{config.epochs}", loss=f"{train_loss:.5f}", val=f"{val:.5f}")
    bar.close()
    return state


def _checked_weights(weights, n: int) -> np.ndarray:
    """(n,) float64 sampling weights; InputError unless finite, non-negative and not all zero."""
    weights = np.asarray(weights, np.float64)
    if weights.shape != (n,) or not np.all(np.isfinite(weights)) or (weights < 0).any():
        raise InputError(f"weights: must be {n} finite non-negative numbers, got shape {weights.shape}")
    if weights.sum() <= 0:
        raise InputError("weights: all zero")
    return weights


def _show_step(bar, epoch: str, loss: float) -> None:
    bar.set_postfix(epoch=epoch, loss=f"{loss:.5f}", refresh=False)
    bar.update()


def _check_data(windows, targets, net: NetConfig, name: str):
    if windows.ndim != 4 or windows.shape[1:] != (net.window, net.window, net.channels):
        raise InputError(
            f"{name}: windows must be (n, {net.window}, {net.window}, {net.channels}), got {windows.shape}"
        )
    if targets.shape != (windows.shape[0], net.k):
        raise InputError(f"{name}: targets must be ({windows.shape[0]}, {net.k}), got {targets.shape}")
    if windows.shape[0] == 0:
        raise InputError(f"{name}: no training pairs")
    for part, values in (("windows", windows), ("targets", targets)):
        if not np.isfinite(values).all():
            raise InputError(f"{name}: {part} hold {int((~np.isfinite(values)).sum()):,} NaN or infinite values")


def write_history(history: list[dict], run_dir: Path) -> None:
    """history.json and history.csv (epoch, train_loss, val_loss, step), each written atomically."""
    with atomic_path(run_dir / "history.json") as tmp:
        tmp.write_text(json.dumps(history, indent=1))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(history[0]))
    writer.writeheader()
    writer.writerows(history)
    with atomic_path(run_dir / "history.csv") as tmp:
        tmp.write_text(buf.getvalue())


def convert_legacy(run_dir: str | Path, dest_dir: str | Path) -> int:
    """Re-save the best checkpoint of a run in the layout of bff_jax 0.1 in today's layout.

    Reads `<run_dir>/checkpoints/best/<epoch>/` (the whole TrainState as one
    item), restored against the state its network and training settings
    give, and writes `<dest_dir>/checkpoints/<epoch>/` with the validation
    loss of that epoch as metric. Returns the epoch.
    """

    def target_for(meta: dict):
        net = models.from_dict(meta["net"], meta.get("model", models.DEFAULT))
        return jax.eval_shape(lambda: create_state(net, TrainConfig(**meta["train"])))

    epoch, meta, state = checkpoints.read_legacy(Path(run_dir).absolute() / "checkpoints" / "best", target_for)
    val_loss = next(h["val_loss"] for h in meta["history"] if h["epoch"] == epoch)
    mgr = checkpoints.manager(Path(dest_dir).absolute() / "checkpoints", TrainConfig(**meta["train"]).keep_last)
    try:
        checkpoints.save(mgr, epoch, state.variables, state.optimisation, meta, val_loss)
    finally:
        mgr.close()
    return epoch
