"""Running a trained network: centre-pixel priors of windows, in fixed-size batches, from checkpoints."""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import sys
import time
from pathlib import Path

import jax
import numpy as np
from tqdm.auto import tqdm

from bff_jax._files import as_path, atomic_path
from bff_jax.errors import InputError
from bff_jax.parallel import Mesh, batch_sharding, replicated
from bff_jax.prior import checkpoints, models
from bff_jax.prior.checkpoints import Which
from bff_jax.prior.nets import NetConfig, abstract_variables, centre_output


def make_predict(net: NetConfig, centre_only: bool = True):
    """A pure `predict(variables, windows) -> (B, outputs)` centre-pixel priors in inference mode (k
    probabilities, and the concentration last with a concentration head).

    centre_only (the default) runs the cropped up path; False runs the full
    network and takes its centre pixel (the same numbers, slower).
    """
    model = models.build(net)

    def predict(variables, windows):
        if centre_only:
            return model.apply(variables, windows, train=False, centre_only=True)
        return centre_output(model.apply(variables, windows, train=False), net)

    return predict


@functools.lru_cache(maxsize=8)
def jitted_predict(net: NetConfig, mesh: Mesh | None = None):
    """make_predict jitted; with a mesh, windows split over `data` and variables replicated."""
    if mesh is None:
        return jax.jit(make_predict(net))
    return jax.jit(
        make_predict(net), in_shardings=(replicated(mesh), batch_sharding(mesh)), out_shardings=batch_sharding(mesh)
    )


EXPORT_SUFFIX = ".bff_jax-predict.jaxexport"


def cached_predict(net: NetConfig, variables, batch: int, folder: str | Path | None = None):
    """`jitted_predict(net)`, or, where JAX's persistent compilation cache is on, that program exported once
    (`jax.export`) into the cache folder and read back by later processes: a warm call skips tracing the
    network (a second on 2 cores) and finds its compiled program in the cache.

    The file is keyed by the network, the batch, the variables' shapes, JAX's version and the backend; one
    that cannot be read is exported again. `folder` defaults to the compilation cache's.
    """
    folder = folder or jax.config.jax_compilation_cache_dir  # type: ignore[attr-defined]
    if not folder:
        return jitted_predict(net)
    abstract = jax.tree_util.tree_map(lambda a: jax.ShapeDtypeStruct(np.shape(a), np.asarray(a).dtype), variables)
    windows = jax.ShapeDtypeStruct((batch, net.window, net.window, net.channels), np.float32)
    leaves = [(a.shape, str(a.dtype)) for a in jax.tree_util.tree_leaves(abstract)]
    spec = [net.to_dict(), batch, leaves, str(jax.tree_util.tree_structure(abstract)), jax.__version__]
    key = hashlib.sha256(json.dumps(spec + [jax.default_backend()], default=str).encode()).hexdigest()[:40]
    path = Path(folder) / f"{key}{EXPORT_SUFFIX}"
    try:
        exported = jax.export.deserialize(bytearray(path.read_bytes()))
    except Exception:  # absent, truncated or from another JAX: export it (again)
        exported = jax.export.export(jax.jit(make_predict(net)))(abstract, windows)
        with contextlib.suppress(OSError), atomic_path(path) as tmp:  # a read-only cache: just not kept
            tmp.write_bytes(exported.serialize())
    return jax.jit(exported.call)


def batched(fn, inputs: np.ndarray, batch: int, progress: str | None = None) -> np.ndarray:
    """Apply fn to fixed-size batches (the last one padded), so fn compiles once.

    With `progress` (a label), the first batch, which compiles, is reported as its own step, and the bar
    with its time left counts the batches after it.
    """
    n = inputs.shape[0]
    starts = range(0, n, batch)
    if not starts:
        return np.zeros((0,))

    def run(start: int) -> np.ndarray:
        chunk = inputs[start : start + batch]
        pad = batch - chunk.shape[0]
        if pad:
            chunk = np.concatenate([chunk, np.zeros((pad, *chunk.shape[1:]), chunk.dtype)])
        return np.asarray(fn(chunk))[: batch - pad]

    if progress is not None:
        tqdm.write(f"{progress}: compiling, with the first of {len(starts):,} batches ...", file=sys.stderr)
    began = time.perf_counter()
    outputs = [run(starts[0])]
    if progress is not None:
        took = time.perf_counter() - began
        tqdm.write(f"{progress}: compiled and ran the first batch in {took:.1f} s", file=sys.stderr)
    for start in tqdm(starts[1:], desc=progress, unit="batch", leave=False, disable=progress is None):
        outputs.append(run(start))
    return np.concatenate(outputs)


def load_variables(
    path: str | Path, net: NetConfig | None = None, which: Which = "best"
) -> tuple[NetConfig, dict, dict]:
    """(network config, {'params', 'batch_stats'}, metadata) of a run's best or latest checkpoint.

    Args:
      path: a run folder or its checkpoints/ folder (earlier layouts: also
        checkpoints/best or checkpoints/last).
      net: if given, the checkpoint must have been made for it (clear error otherwise).
      which: "best" (lowest validation loss) or "latest".
    """
    if which not in ("best", "latest"):
        raise InputError(f'which: "best" or "latest", got {which!r:.60}')
    given = as_path(path)
    directory = checkpoints.checkpoints_dir(path)
    if checkpoints.is_legacy(directory):
        return _load_legacy(given, directory, net, which)
    mgr = checkpoints.manager(directory, read_only=True)
    try:
        step = checkpoints.step_of(mgr, which)
        if step is None:
            raise InputError(f"{directory}: holds no complete checkpoint")
        meta = checkpoints.read_meta(mgr, step)
        saved = checkpoints.net_for(meta, net, str(directory / str(step)))
        # A checkpoint with a network digest is restored as saved: the digest binds every leaf's path, dtype,
        # shape and bytes to the network it names, so tracing that network for a target (about a second on
        # 2 cores) would check nothing more.
        target = None if checkpoints.NETWORK_DIGEST in meta else abstract_variables(saved)
        variables, _, meta = checkpoints.restore(mgr, step, target)
    finally:
        mgr.close()
    return saved, variables, meta | {"checkpoint": str(directory / str(step))}


def _load_legacy(given: Path, directory: Path, net: NetConfig | None, which: Which) -> tuple[NetConfig, dict, dict]:
    folder = directory / (
        given.name if given.name in checkpoints.LEGACY_FOLDERS else "last" if which == "latest" else "best"
    )
    epoch, meta, state = checkpoints.read_legacy(folder)
    where = str(folder / str(epoch))
    saved = checkpoints.net_for(meta, net, where)
    variables = {"params": state["params"], "batch_stats": state["batch_stats"]}
    if str(jax.tree_util.tree_structure(variables)) != str(jax.tree_util.tree_structure(abstract_variables(saved))):
        raise InputError(f"{where}: the stored variables do not fit the network it names")
    return saved, variables, meta | {"checkpoint": where}
