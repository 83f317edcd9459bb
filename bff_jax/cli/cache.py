"""JAX's persistent compilation cache for the `bff` command: a network compiled once is reused by later calls.

On by default, in `$XDG_CACHE_HOME/bff_jax/xla` (`~/.cache/bff_jax/xla`).
`--compile-cache DIR` or the environment variable `BFF_COMPILE_CACHE=DIR`
moves it; `--no-compile-cache` or `BFF_COMPILE_CACHE=off` turns it off.
JAX keys each entry by the computation, the JAX version and the machine, so
a stale entry is never used, only left unused.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from bff_jax.errors import ConfigError

ENVIRONMENT = "BFF_COMPILE_CACHE"
_OFF = ("", "0", "off", "no", "none", "false")
# Compilations shorter than this are not worth a file: the cache keeps the network's, not every small kernel's.
MIN_COMPILE_S = 0.2


def add_arguments(p: argparse.ArgumentParser) -> None:
    group = p.add_argument_group("compilation cache")
    where = group.add_mutually_exclusive_group()
    where.add_argument(
        "--compile-cache",
        metavar="DIR",
        help=f"keep compiled XLA programs in DIR for later calls (default: ${ENVIRONMENT}, else "
        "$XDG_CACHE_HOME/bff_jax/xla, ~/.cache/bff_jax/xla)",
    )
    where.add_argument(
        "--no-compile-cache", action="store_true", help=f"compile afresh, keep nothing (or {ENVIRONMENT}=off)"
    )


def default_folder() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "bff_jax" / "xla"


def folder(option: str | None, disabled: bool, environ=os.environ) -> Path | None:
    """The cache folder the options and the environment ask for; None when the cache is off."""
    if disabled:
        return None
    if option is not None:
        return _folder(option, "--compile-cache")
    value = environ.get(ENVIRONMENT)
    if value is not None:
        return None if value.strip().lower() in _OFF else _folder(value, ENVIRONMENT)
    return default_folder()


def _folder(text: str, name: str) -> Path:
    """`text` as the cache folder, or ConfigError naming `name` when it is empty or a file."""
    if not text.strip():
        raise ConfigError(f"{name}: an empty value (name a folder, or turn the cache off with --no-compile-cache)")
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{name} {path}: is a file, not a folder for the compilation cache")
    return path


def enable(path: Path | None) -> None:
    """Point JAX's persistent compilation cache at `path` (None: leave it off)."""
    if path is None:
        return
    import jax

    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)
