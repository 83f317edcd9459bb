"""Strict, fast JAX for the whole suite."""

import os

# Tests build tiny networks: LLVM optimisation costs more compile time than it saves.
os.environ.setdefault("XLA_FLAGS", "--xla_backend_optimization_level=0")
# The bff command's compilation cache stays out of the user's home (the cache's own test turns it on).
os.environ["BFF_COMPILE_CACHE"] = "off"

import jax
import numpy as np
import pytest

jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_platforms", "cpu")
# Two host devices, so data parallelism is tested on CPU.
jax.config.update("jax_num_cpu_devices", 2)


@pytest.fixture
def rng():
    return np.random.default_rng(0)
