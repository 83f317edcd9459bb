"""Timing, memory and machine facts the benchmark's rows are made of."""

from __future__ import annotations

import contextlib
import importlib.metadata
import os
import platform
import re
import time
from pathlib import Path

import jax
import numpy as np

import bff_jax
from bff_jax._system import available_bytes, proc_mb

GRID = bff_jax.Grid((-42.0, -40.0), 1.0, (60, 100))

SIZE_STEP = 2000


def synthetic_observations(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    x0, x1, y0, y1 = GRID.extent
    x = rng.uniform(x0, x1, n)
    y = rng.uniform(y0, y1, n)
    # Direction depends on position so that floor fields carry information.
    a = np.mod(np.arctan2(np.sin(0.1 * y), np.cos(0.07 * x)) + rng.normal(0, 0.6, n), 2 * np.pi)
    return x, y, a


def synthetic_priors():
    rng = np.random.default_rng(1)
    return {f"prior{i}": rng.dirichlet(np.ones(8), GRID.shape) for i in range(3)}


class PeakMemory:
    """Peak resident memory (MB) of the process during a `with` block.

    On Linux the kernel's high-water mark (VmHWM) is reset on entry, so the
    peak is that of the block; elsewhere it is the process's peak so far.
    """

    def __enter__(self):
        _reset_high_water_mark()
        return self

    def __exit__(self, *exc):
        self.mb = _high_water_mark_mb()
        return False


def _reset_high_water_mark():
    with contextlib.suppress(OSError):  # not Linux: the peak is the process's so far
        Path("/proc/self/clear_refs").write_text("5")


def _high_water_mark_mb() -> float:
    peak = proc_mb("/proc/self/status", "VmHWM")
    if peak is None:
        import resource

        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return peak


def available_mb() -> float:
    """Memory the kernel says is available, MB; infinite where unknown."""
    return available_bytes() / 2**20


def current_rss_mb() -> float:
    rss = proc_mb("/proc/self/status", "VmRSS")
    return float("nan") if rss is None else rss


def timed(fn, repeats: int = 3):
    """(first call seconds, best of later calls seconds, peak MB, result)."""
    with PeakMemory() as peak:
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn())
        first = time.perf_counter() - t0
        best = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            out = jax.block_until_ready(fn())
            best = min(best, time.perf_counter() - t0)
    return first, best, peak.mb, out


def row(step: str, first: float, steady: float, peak_mb: float, **extra) -> dict:
    return {"step": step, "first_call_or_compile_s": first, "steady_s": steady, "peak_rss_mb": peak_mb, **extra}


def machine() -> dict:
    return {
        "platform": platform.platform(),
        "processor": _cpu_name(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jaxlib": importlib.metadata.version("jaxlib"),
        "flax": importlib.metadata.version("flax"),
        "numpy": np.__version__,
        "devices": [str(d) for d in jax.devices()],
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "glibc_tunables": os.environ.get("GLIBC_TUNABLES", ""),
        "transparent_hugepages": _transparent_hugepages(),
    }


def _transparent_hugepages() -> str:
    """The kernel's THP mode (the bracketed word of /sys/kernel/mm/transparent_hugepage/enabled), or ""."""
    try:
        text = Path("/sys/kernel/mm/transparent_hugepage/enabled").read_text()
    except OSError:
        return ""
    match = re.search(r"\[(\w+)\]", text)
    return match.group(1) if match else ""


def _cpu_name() -> str:
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()
