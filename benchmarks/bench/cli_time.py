"""How fast the command line answers: `import bff_jax`, `bff --help`, and `bff prior` cold and warm.

Each is a fresh process, timed from outside, the best (imports, help) or the
median (prior) of `repeats` runs. Cold: a compilation cache folder of its
own, empty; warm: the same command again on the cache the cold call filled.
The commands run as a user runs them: without the Makefile's XLA_FLAGS and
GLIBC_TUNABLES, which are for training jobs.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks.bench.measure import row
from bff_jax.io import datasets

THOR_MAP = Path(__file__).resolve().parents[3] / "shared" / "data" / "thor" / "thor3.yaml"


def prior_map() -> Path:
    """THÖR3's map where the shared data is, else the embedded library's."""
    return THOR_MAP if THOR_MAP.is_file() else datasets.default_data_dir() / "KTH_track" / "map.yaml"


USER_ENV = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "GLIBC_TUNABLES")}


def wall_s(command: list[str]) -> float:
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, env=USER_ENV)
    elapsed = time.perf_counter() - start
    if done.returncode:
        raise RuntimeError(f"{' '.join(command)} failed: {done.stderr.strip()[-500:]}")
    return elapsed


def bench_cli(args) -> tuple[list[dict], dict]:
    """Rows for the import, --help and bff prior timings; extra: the same numbers by name."""
    python = sys.executable
    repeats = max(args.repeats, 1)
    imports = min(wall_s([python, "-c", "import bff_jax"]) for _ in range(repeats))
    helps = min(wall_s([python, "-m", "bff_jax", "--help"]) for _ in range(repeats))
    jax_free = subprocess.run(
        [python, "-c", "import sys, bff_jax.cli.main as m; m.build_parser(); print('jax' in sys.modules)"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    cold, warm = [], []
    map_yaml = prior_map()
    with tempfile.TemporaryDirectory() as folder:
        for i in range(repeats):
            cache = Path(folder) / f"cache{i}"
            command = [python, "-m", "bff_jax", "prior", "--map", str(map_yaml), "--out", f"{folder}/p{i}.npz"]
            command += ["--compile-cache", str(cache)]
            cold.append(wall_s(command))
            warm.append(wall_s(command))
    extra: dict[str, Any] = {
        "import_bff_jax_s": imports,
        "bff_help_s": helps,
        "help_loads_jax": jax_free == "True",
        "prior_map": str(map_yaml),
        "prior_cold_s": statistics.median(cold),
        "prior_warm_s": statistics.median(warm),
        "prior_runs": {"cold": cold, "warm": warm},
    }
    extra["warm_over_cold"] = extra["prior_warm_s"] / extra["prior_cold_s"]
    nan = float("nan")
    rows = [
        row("python -c 'import bff_jax' (fresh process)", imports, imports, nan),
        row("bff --help (fresh process)", helps, helps, nan),
        row(
            f"bff prior --map {map_yaml.name}, 1 m cells: cold, then warm cache",
            extra["prior_cold_s"],
            extra["prior_warm_s"],
            nan,
        ),
    ]
    return rows, extra
