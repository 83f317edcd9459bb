"""The prior network architectures by name: each a configuration dataclass and the flax module it builds.

Training, inference and checkpoints build networks only through `build`,
`from_dict` and `name_of`, so a second architecture plugs in with one
`register` call: its configuration needs `window`, `channels`, `k`,
`outputs`, `scales`, `inputs`, `concentration_head`, `architecture()` and
`to_dict()`/`from_dict()` as `NetConfig` has, and its module
`__call__(x, *, train, centre_only=False)` returning (B, outputs) (k priors,
then the concentration with a concentration head) when `centre_only`. A
checkpoint records the name (`meta["model"]`; one written before names were
recorded is an FC-DenseNet).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp

from bff_jax.errors import ConfigError
from bff_jax.prior.nets import FCDenseNet, NetConfig

DEFAULT = "fc-densenet"


@dataclasses.dataclass(frozen=True)
class Architecture:
    """A registered architecture: its name, configuration dataclass and flax module class."""

    name: str
    config: Any
    module: Any


_ARCHITECTURES: dict[str, Architecture] = {}


def register(name: str, config: type, module: type) -> None:
    """Make an architecture known by `name` (ConfigError if the name or the configuration class is taken)."""
    if name in _ARCHITECTURES or any(a.config is config for a in _ARCHITECTURES.values()):
        raise ConfigError(f"model {name!r}: already registered, or its configuration class is")
    _ARCHITECTURES[name] = Architecture(name, config, module)


def names() -> list[str]:
    return list(_ARCHITECTURES)


def name_of(config) -> str:
    """The registered name of a configuration's architecture."""
    for architecture in _ARCHITECTURES.values():
        if type(config) is architecture.config:
            return architecture.name
    raise ConfigError(f"{type(config).__name__}: not the configuration of a registered model ({', '.join(names())})")


def build(config):
    """The flax module of a configuration."""
    return _ARCHITECTURES[name_of(config)].module(config)


def init_variables(config, key, batch: int = 1):
    """{'params': ..., 'batch_stats': ...} of a freshly initialised network of this configuration."""
    x = jnp.zeros((batch, config.window, config.window, config.channels), jnp.float32)
    return build(config).init({"params": key}, x, train=False)


def from_dict(record: dict, name: str = DEFAULT):
    """The configuration of architecture `name` written as `record` (`to_dict`)."""
    if name not in _ARCHITECTURES:
        raise ConfigError(f"model {name!r}: not a registered architecture ({', '.join(names())})")
    return _ARCHITECTURES[name].config.from_dict(record)


register(DEFAULT, NetConfig, FCDenseNet)
