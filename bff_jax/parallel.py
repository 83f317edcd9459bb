"""Data parallelism: work split over a mesh with a `data` axis, state replicated.

Training and prior-map inference take a mesh (`bff_jax.prior.train.fit(..., mesh=)`,
`train.jitted_train_step`, `inference.jitted_predict`, `prior_maps.prior_map`);
`sharded_likelihood_curves` splits the observations for counting and the
sample sizes for the curves.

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

from bff_jax._checks import check_k, check_points, check_sizes, check_sizes_within, whole
from bff_jax.errors import InputError
from bff_jax.floor_field import count_outside, cumulative_counts, pad_off_grid, transition_counts
from bff_jax.grid import Grid, check_grid
from bff_jax.likelihood import Alpha, Curves, Missing, curves_from_counts

DATA = "data"


def data_mesh(devices=None) -> Mesh:
    """A 1-D mesh over the given (default: all) devices, axis name "data".

    The axis is Auto: the compiler propagates shardings (the per-sample random
    draws of augmentation and dropout follow the batch's), rather than every
    operation having to state them.
    """
    try:
        devices = jax.devices() if devices is None else list(devices)
    except TypeError:
        raise InputError(f"devices: a list of JAX devices, got {type(devices).__name__}") from None
    if not devices or not all(isinstance(d, jax.Device) for d in devices):
        raise InputError(f"devices: one or more JAX devices (jax.devices()), got {devices!r:.80}")
    return jax.make_mesh((len(devices),), (DATA,), devices=devices, axis_types=(jax.sharding.AxisType.Auto,))


def batch_sharding(mesh: Mesh) -> NamedSharding:
    return NamedSharding(mesh, PartitionSpec(DATA))


def replicated(mesh: Mesh) -> NamedSharding:
    return NamedSharding(mesh, PartitionSpec())


def check_divisible(batch: int, mesh: Mesh, what: str = "batch"):
    _check_mesh(mesh)
    if not whole(batch, 1):
        raise InputError(f"{what}: a whole number >= 1, got {batch!r:.40}")
    n = mesh.devices.size
    if batch % n:
        raise InputError(f"{what} {batch} is not divisible by the {n} devices of the mesh")


def _check_mesh(mesh) -> None:
    if not isinstance(mesh, Mesh):
        raise InputError(f"mesh: a jax Mesh (data_mesh()), got {type(mesh).__name__}")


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


def sharded_likelihood_curves(
    mesh: Mesh,
    grid: Grid,
    fit: tuple,
    evaluation: tuple,
    sizes,
    priors: Mapping[str, object] | None = None,
    *,
    alpha: Alpha = 5.0,
    missing: Missing = "uniform",
    k: int = 8,
) -> Curves:
    """`likelihood.likelihood_curves` with the work split over the mesh's `data` axis (options by name).

    Both observation sets are split over the devices for counting (each
    device scatter-adds its share; XLA sums the partial counts), and the
    sample-size axis of the count tensors is split for the curves, so each
    device evaluates its sizes' models for all priors. The result
    equals `likelihood_curves` (counts exactly, curves to float rounding).
    """
    _check_mesh(mesh)
    check_grid(grid)
    k = check_k(k)
    for name, points in (("fit", fit), ("evaluation", evaluation)):
        if not isinstance(points, (tuple, list)) or len(points) != 3:
            raise InputError(f"{name}: a tuple (x, y, angles) of equal-length arrays")
    fit, evaluation = check_points(*fit), check_points(*evaluation)
    sizes = check_sizes(sizes)
    n_fit, n_eval = int(np.size(fit[0])), int(np.size(evaluation[0]))
    check_sizes_within(sizes, n_fit)
    n_dev = mesh.devices.size
    data = batch_sharding(mesh)
    fx, fy, fa = (jax.device_put(a, data) for a in pad_off_grid(grid, *fit, n_dev))
    ex, ey, ea = (jax.device_put(a, data) for a in pad_off_grid(grid, *evaluation, n_dev))
    # Padded sizes repeat the last; their curves are dropped below.
    n_t = sizes.size
    padded = np.concatenate([sizes, np.full(-n_t % n_dev, sizes[-1], np.int64)])
    cumulative = jax.device_put(cumulative_counts(grid, fx, fy, fa, padded, k), data)
    curves = curves_from_counts(
        cumulative,
        transition_counts(grid, ex, ey, ea, k),
        padded,
        grid,
        n_eval,
        n_fit,
        count_outside(grid, *fit[:2]),
        priors,
        alpha,
        missing,
    )
    return dataclasses.replace(
        curves,
        n=curves.n[:n_t],
        values={m: v[:n_t] for m, v in curves.values.items()},
        alphas={m: v[:n_t] for m, v in curves.alphas.items()},
    )
