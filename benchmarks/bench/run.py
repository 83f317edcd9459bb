"""Benchmarks at the paper's scale, written to bench.json and bench.md.

limits: the machine's memory bandwidth (a large NumPy copy) and float32
matmul rate (jitted 4096^3), the physical limits the other rows are read against.
core: synthetic observations on an ATC-sized 1 m grid (60 x 100 cells):
counts of the evaluation set plus full curves (71 sample sizes of 2000, five
models: FF, BFF(uniform) and three priors), against a plain per-observation
Python loop on a subset, in the same run.
ingest: reading the curated CSV format, plain and gzip (MB/s, rows/s).
stream: a 10x larger evaluation set (85 million rows by default) as one
curated CSV on disk, counts and curves in one streamed pass; the peak memory
of that pass is checked against a bound far below the file's size.
network: the default FC-DenseNet's train step at batch 32 and 256 (whole
windows and centre-only training) and prior-map inference (centre-only and
whole network), compile time apart, FLOPs from XLA's cost analysis.
profile: where the train step's time goes, per layer and per XLA operation
kind, from a profiler trace.
peer: the same network written in PyTorch (benchmarks/peer_torch.py, run by
an interpreter that has torch, never this project's) against this one.
cli: `import bff_jax`, `bff --help`, and `bff prior` cold and warm (the compilation cache).
predict: sampled futures of 90 people (20 samples, 30 steps of 0.4 s) in a THÖR3-sized room, per walls rule.
Every step's peak resident memory is measured (Linux: VmHWM, reset before it).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from benchmarks.bench.cli_time import bench_cli
from benchmarks.bench.config import Config
from benchmarks.bench.core import bench_core, bench_ingest, bench_limits, bench_stream
from benchmarks.bench.measure import machine
from benchmarks.bench.network import bench_network, bench_profile
from benchmarks.bench.peer import bench_peer
from benchmarks.bench.predict import bench_predict
from benchmarks.bench.report import markdown
from bff_jax._files import atomic_path

SECTIONS = {
    "limits": bench_limits,
    "core": bench_core,
    "ingest": bench_ingest,
    "stream": bench_stream,
    "network": bench_network,
    "profile": bench_profile,
    "peer": bench_peer,
    "cli": bench_cli,
    "predict": bench_predict,
}


def run(config: Config, workdir: Path) -> dict:
    """Run the chosen sections, writing bench.json and bench.md to `workdir` after each; returns the result."""
    out = Path(workdir)
    result: dict = {"config": dataclasses.asdict(config), "machine": machine(), "steps": []}
    out.mkdir(parents=True, exist_ok=True)
    for name in config.sections:
        print(f"bench: {name}", flush=True)
        rows, extra = SECTIONS[name](config)
        result["steps"] += rows
        result[name] = extra
        write_results(result, out)  # after every section, so a later failure keeps what was measured
    print(markdown(result))
    return result


def write_results(result: dict, out: Path) -> None:
    for name, content in (("bench.json", json.dumps(result, indent=1)), ("bench.md", markdown(result))):
        with atomic_path(out / name) as tmp:
            tmp.write_text(content)
