"""The CSV engine comparison of docs/speed.md: the NumPy parser of commit 246b641 against today's pyarrow reader.

python docs/compare_csv_engines.py   (from the repository root, with the project's .venv)

Reads the bench's ingest files (2,000,000 rows, plain and gzip) three times
with each engine and prints the best times as JSON.
"""

import importlib.util
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bff_jax.app.bench import synthetic_tracks
from bff_jax.io.tracks import iter_curated_csv, write_curated_csv

OLD_COMMIT = "246b641"
ROWS = 2_000_000


def old_reader(tmp: Path):
    """iter_curated_csv of the old bff_jax/tracks.py, imported from git."""
    source = subprocess.run(
        ["git", "show", f"{OLD_COMMIT}:bff_jax/tracks.py"], capture_output=True, text=True, check=True
    ).stdout
    path = tmp / "old_tracks.py"
    path.write_text(source.replace("from bff_jax._io import atomic_path", "from bff_jax._files import atomic_path"))
    spec = importlib.util.spec_from_file_location("old_tracks", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["old_tracks"] = module
    spec.loader.exec_module(module)
    return module.iter_curated_csv


def main():
    result = {"rows": ROWS}
    with tempfile.TemporaryDirectory() as tmp:
        engines = {"hand-written (NumPy)": old_reader(Path(tmp)), "pyarrow": iter_curated_csv}
        tracks = synthetic_tracks(ROWS, seed=2)
        for name in ("plain", "gzip"):
            path = Path(tmp) / ("obs.csv.gz" if name == "gzip" else "obs.csv")
            write_curated_csv(tracks, path, length_unit="mm")
            size = path.stat().st_size
            result[name] = {"bytes": size}
            for engine, reader in engines.items():
                best = float("inf")
                for _ in range(3):
                    t0 = time.perf_counter()
                    x = np.concatenate([chunk.x for chunk in reader(path, "mm")])
                    best = min(best, time.perf_counter() - t0)
                assert x.size == ROWS
                result[name][engine] = {"seconds": best, "MB_per_s": size / 1e6 / best, "rows_per_s": ROWS / best}
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
