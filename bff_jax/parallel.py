"""Data parallelism: work split over a mesh with a `data` axis, state replicated.

Training and prior-map inference take a mesh (`train.fit(..., mesh=)`,
`train.jitted_train_step`, `train.jitted_predict`, `prior_maps.prior_map`);
`sharded_likelihood_curves` splits the observations for counting and the
checkpoints for the curves.

Multi-host: call `jax.distributed.initialize()` on every host first (see the
JAX docs); `data_mesh()` then spans all hosts' devices and each host feeds
its share of the global batch.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from bff_jax._checks import check_checkpoints_within, check_points
from bff_jax.directions import _check_k
from bff_jax.floor_field import count_outside, cumulative_counts, pad_off_grid, transition_counts
from bff_jax.grid import Grid
from bff_jax.likelihood import Curves, curves_from_counts

DATA = "data"


def data_mesh(devices=None) -> Mesh:
    """A 1-D mesh over the given (default: all) devices, axis name "data".

    The axis is Auto: the compiler propagates shardings (the per-sample random
    draws of augmentation and dropout follow the batch's), rather than every
    operation having to state them.
    """
    devices = jax.devices() if devices is None else list(devices)
    return jax.make_mesh((len(devices),), (DATA,), devices=devices, axis_types=(jax.sharding.AxisType.Auto,))


def batch_sharding(mesh: Mesh) -> NamedSharding:
    return NamedSharding(mesh, PartitionSpec(DATA))


def replicated(mesh: Mesh) -> NamedSharding:
    return NamedSharding(mesh, PartitionSpec())


def check_divisible(batch: int, mesh: Mesh, what: str = "batch"):
    n = mesh.devices.size
    if batch % n:
        raise ValueError(f"{what} {batch} is not divisible by the {n} devices of the mesh")




def sharded_likelihood_curves(
    mesh: Mesh, grid: Grid, fit: tuple, evaluation: tuple, checkpoints, priors: Mapping[str, object] | None = None,
    alpha: float | str = 5.0, missing: str = "uniform", k: int = 8,
) -> Curves:
    """`likelihood.likelihood_curves` with the work split over the mesh's `data` axis.

    Both observation sets are split over the devices for counting (each
    device scatter-adds its share; XLA sums the partial counts), and the
    checkpoint axis of the count tensors is split for the curves, so each
    device evaluates its checkpoints' models for all priors. The result
    equals `likelihood_curves` (counts exactly, curves to float rounding).
    """
    k = _check_k(k)
    fit, evaluation = check_points(*fit), check_points(*evaluation)
    checkpoints = np.asarray(checkpoints, np.int64)
    n_fit, n_eval = int(np.size(fit[0])), int(np.size(evaluation[0]))
    check_checkpoints_within(checkpoints, n_fit)
    n_dev = mesh.devices.size
    data = batch_sharding(mesh)
    fit_sharded = [jax.device_put(a, data) for a in pad_off_grid(grid, *fit, n_dev)]
    eval_sharded = [jax.device_put(a, data) for a in pad_off_grid(grid, *evaluation, n_dev)]
    # Padded checkpoints repeat the last; their curves are dropped below.
    n_t = checkpoints.size
    padded = np.concatenate([checkpoints, np.full(-n_t % n_dev, checkpoints[-1], np.int64)])
    cumulative = jax.device_put(cumulative_counts(grid, *fit_sharded, padded, k), data)
    curves = curves_from_counts(cumulative, transition_counts(grid, *eval_sharded, k), padded, grid, n_eval, n_fit,
                                count_outside(grid, *fit[:2]), priors, alpha, missing)
    return dataclasses.replace(curves, n=curves.n[:n_t], values={m: v[:n_t] for m, v in curves.values.items()},
                               alphas={m: v[:n_t] for m, v in curves.alphas.items()})
