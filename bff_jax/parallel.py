"""Data parallelism: the batch sharded over a mesh with a `data` axis, state replicated.

Multi-host: call `jax.distributed.initialize()` on every host first (see the
JAX docs); `data_mesh()` then spans all hosts' devices and each host feeds
its share of the global batch.
"""

from __future__ import annotations

import functools

import jax
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from bff_jax.nets import NetConfig
from bff_jax.train import TrainConfig, make_predict, make_train_step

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


@functools.lru_cache(maxsize=8)
def sharded_train_step(net: NetConfig, config: TrainConfig, mesh: Mesh):
    """The pure train step jitted with the batch split over `data` and the state replicated.

    Batch statistics are means over the whole (global) batch: XLA inserts the
    cross-device reductions, so the result equals one device's up to float rounding.
    """
    rep, data = replicated(mesh), batch_sharding(mesh)
    return jax.jit(make_train_step(net, config), in_shardings=(rep, data, data), out_shardings=(rep, rep),
                   donate_argnums=0)


@functools.lru_cache(maxsize=8)
def sharded_predict(net: NetConfig, mesh: Mesh):
    """Centre-pixel priors with the windows split over `data`, variables replicated."""
    return jax.jit(make_predict(net), in_shardings=(replicated(mesh), batch_sharding(mesh)),
                   out_shardings=batch_sharding(mesh))
