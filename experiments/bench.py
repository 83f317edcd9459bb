"""Benchmarks of the Bayesian core at the paper's scale.

python -m experiments.bench [--n-eval 8500000] [--out runs/bench]

Synthetic observations on an ATC-sized 1 m grid (60 x 100 cells): counts of
the evaluation set plus full curves (71 checkpoints of 2000, five models: FF,
BFF(uniform) and three priors), against a plain per-observation Python loop
on a subset. Writes bench.json and bench.md with machine, versions and command.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import jax
import numpy as np

import bff_jax

GRID = bff_jax.Grid((-42.0, -40.0), 1.0, (60, 100))


def synthetic_observations(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    x0, x1, y0, y1 = GRID.extent
    x = rng.uniform(x0, x1, n)
    y = rng.uniform(y0, y1, n)
    # Direction depends on position so that floor fields carry information.
    a = np.arctan2(np.sin(0.1 * y), np.cos(0.07 * x)) + rng.normal(0, 0.6, n)
    return x, y, a


def timed(fn, repeats: int = 3):
    """(first call seconds, best of later calls seconds, result)."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn())
    first = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t0)
    return first, best, out


def loop_curves_seconds_per_observation(x, y, a, priors, n_sub: int) -> float:
    """Seconds per observation and model of a per-observation loop (one checkpoint)."""
    k = 8
    model = np.asarray(priors[0])
    width = 2 * np.pi / k
    t0 = time.perf_counter()
    total = 0.0
    for xi, yi, ai in zip(x[:n_sub], y[:n_sub], a[:n_sub]):
        r = int((yi - GRID.origin[1]) // GRID.resolution)
        c = int((xi - GRID.origin[0]) // GRID.resolution)
        b = int(((ai % (2 * np.pi)) + width / 2) // width) % k
        total += model[r, c, b]
    return (time.perf_counter() - t0) / n_sub


def machine() -> dict:
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "numpy": np.__version__,
        "devices": [str(d) for d in jax.devices()],
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-eval", type=int, default=8_500_000)
    parser.add_argument("--n-fit", type=int, default=140_000)
    parser.add_argument("--chunk", type=int, default=2000)
    parser.add_argument("--loop-subset", type=int, default=200_000)
    parser.add_argument("--out", type=Path, default=Path("runs/bench"))
    args = parser.parse_args(argv)

    x, y, a = synthetic_observations(args.n_eval)
    rng = np.random.default_rng(1)
    priors = {f"prior{i}": rng.dirichlet(np.ones(8), GRID.shape) for i in range(3)}
    checkpoints = bff_jax.chunk_checkpoints(args.n_fit, args.chunk)
    fit = (x[: args.n_fit], y[: args.n_fit], a[: args.n_fit])

    first_c, best_c, _ = timed(lambda: bff_jax.transition_counts(GRID, x, y, a))
    first_k, best_k, curves = timed(
        lambda: bff_jax.likelihood_curves(GRID, fit, (x, y, a), checkpoints, priors, alpha=5.0)
    )
    n_models = len(curves.values)
    per_obs = loop_curves_seconds_per_observation(x, y, a, list(priors.values()), args.loop_subset)
    loop_total = per_obs * args.n_eval * len(checkpoints) * n_models
    rows = [
        ("counts of the evaluation set", first_c, best_c),
        (f"counts + full curves ({len(checkpoints)} checkpoints x {n_models} models)", first_k, best_k),
    ]
    result = {
        "command": " ".join([Path(sys.executable).name, "-m", "experiments.bench", *(argv or sys.argv[1:])]),
        "machine": machine(),
        "n_eval": args.n_eval,
        "n_checkpoints": len(checkpoints),
        "n_models": n_models,
        "steps": [{"step": s, "first_call_s": f, "steady_s": b} for s, f, b in rows],
        "loop_seconds_per_observation_and_model": per_obs,
        "loop_estimate_full_curves_s": loop_total,
        "speedup_vs_loop": loop_total / best_k,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench.json").write_text(json.dumps(result, indent=1))
    lines = [
        f"Command: `{result['command']}`  ",
        f"Machine: {result['machine']['processor']}, {result['machine']['cpus']} CPUs, "
        f"JAX {jax.__version__} on {result['machine']['devices'][0]}",
        "",
        "| step | first call (s, incl. compile) | steady (s) |",
        "|---|---|---|",
        *[f"| {s} | {f:.2f} | {b:.3f} |" for s, f, b in rows],
        f"| per-observation Python loop, estimated for the same curves | | {loop_total:,.0f} |",
        "",
        f"Speed-up over the loop: {result['speedup_vs_loop']:,.0f}x "
        f"(loop measured on {args.loop_subset:,} observations: {per_obs * 1e6:.2f} us per observation and model).",
    ]
    (args.out / "bench.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
