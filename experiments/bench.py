"""Benchmarks at the paper's scale.

python -m experiments.bench [--sections core,ingest,network] [--n-eval 8500000] [--out runs/bench]

core: synthetic observations on an ATC-sized 1 m grid (60 x 100 cells):
counts of the evaluation set plus full curves (71 checkpoints of 2000, five
models: FF, BFF(uniform) and three priors), against a plain per-observation
Python loop on a subset.
ingest: reading the curated CSV format, plain and gzip (MB/s, rows/s).
network: the default FC-DenseNet's train step at batch 32 and prior-map
inference at batch 256, compile time apart, FLOPs from XLA's cost analysis.
Writes bench.json and bench.md with machine, versions and command.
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
from bff_jax import nets, train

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


def bench_core(args) -> tuple[list[tuple[str, float, float]], dict]:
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
        (f"counts of {args.n_eval:,} observations", first_c, best_c),
        (f"counts + full curves ({len(checkpoints)} checkpoints x {n_models} models)", first_k, best_k),
        (f"per-observation Python loop, estimated for the same curves ({per_obs * 1e6:.2f} us per observation and model)",
         float("nan"), loop_total),
    ]
    extra = {"n_eval": args.n_eval, "n_checkpoints": len(checkpoints), "n_models": n_models,
             "loop_seconds_per_observation_and_model": per_obs, "speedup_vs_loop": loop_total / best_k}
    return rows, extra


def bench_ingest(args) -> tuple[list[tuple[str, float, float]], dict]:
    """Reading the curated CSV format, plain and gzip, streamed in 16 MB blocks."""
    import tempfile

    from bff_jax.tracks import Tracks, iter_curated_csv, write_curated_csv

    x, y, a = synthetic_observations(args.ingest_rows, seed=2)
    n = len(x)
    tracks = Tracks(time=np.arange(n) * 0.04, person_id=np.arange(n) // 300, x=x, y=y,
                    velocity=np.full(n, 1.2), motion_angle=a)
    rows, extra = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("plain", "gzip"):
            path = Path(tmp) / ("obs.csv.gz" if name == "gzip" else "obs.csv")
            write_curated_csv(tracks, path, length_unit="mm")
            size = path.stat().st_size
            t0 = time.perf_counter()
            read = sum(len(chunk) for chunk in iter_curated_csv(path, "mm"))
            seconds = time.perf_counter() - t0
            assert read == n
            rows.append((f"ingest {name} CSV ({size / 1e6:.0f} MB on disk, {n:,} rows)", float("nan"), seconds))
            extra[name] = {"bytes": size, "seconds": seconds, "MB_per_s": size / 1e6 / seconds, "rows_per_s": n / seconds}
    return rows, extra


def flops(compiled) -> float:
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return float(cost.get("flops", float("nan")))


def bench_network(args) -> tuple[list[tuple[str, float, float]], dict]:
    net = nets.NetConfig()
    cfg = train.TrainConfig(batch_size=args.train_batch)
    state = train.create_state(net, cfg)
    rng = np.random.default_rng(0)
    windows = (rng.random((args.train_batch, 64, 64, 1)) < 0.3).astype(np.float32)
    targets = rng.dirichlet(np.ones(8), args.train_batch).astype(np.float32)
    step = jax.jit(train.make_train_step(net, cfg))
    t0 = time.perf_counter()
    step_compiled = step.lower(state, windows, targets).compile()
    step_compile = time.perf_counter() - t0
    _, step_s, _ = timed(lambda: step_compiled(state, windows, targets), repeats=args.repeats)

    predict = jax.jit(train.make_predict(net))
    variables = train.variables_of(state)
    infer_windows = (rng.random((args.infer_batch, 64, 64, 1)) < 0.3).astype(np.float32)
    t0 = time.perf_counter()
    predict_compiled = predict.lower(variables, infer_windows).compile()
    predict_compile = time.perf_counter() - t0
    _, predict_s, _ = timed(lambda: predict_compiled(variables, infer_windows), repeats=args.repeats)
    window_flops = flops(predict_compiled) / args.infer_batch
    rows = [
        (f"train step, batch {args.train_batch} (compile apart)", step_compile, step_s),
        (f"prior-map inference, batch {args.infer_batch} (compile apart)", predict_compile, predict_s),
    ]
    extra = {
        "parameters": nets.parameter_count(net),
        "train_step_flops": flops(step_compiled),
        "inference_flops_per_window": window_flops,
        "windows_per_second": args.infer_batch / predict_s,
    }
    return rows, extra


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sections", default="core,ingest,network", help="comma-separated: core, ingest, network")
    parser.add_argument("--ingest-rows", type=int, default=2_000_000)
    parser.add_argument("--n-eval", type=int, default=8_500_000)
    parser.add_argument("--n-fit", type=int, default=140_000)
    parser.add_argument("--chunk", type=int, default=2000)
    parser.add_argument("--loop-subset", type=int, default=200_000)
    parser.add_argument("--train-batch", type=int, default=32)
    parser.add_argument("--infer-batch", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("runs/bench"))
    args = parser.parse_args(argv)
    sections = {"core": bench_core, "ingest": bench_ingest, "network": bench_network}
    chosen = [s.strip() for s in args.sections.split(",") if s.strip()]
    unknown = set(chosen) - set(sections)
    if unknown:
        parser.error(f"unknown sections {sorted(unknown)}; choose from {sorted(sections)}")

    rows, extra = [], {}
    for name in chosen:
        r, e = sections[name](args)
        rows += r
        extra[name] = e
    result = {
        "command": " ".join(["python", "-m", "experiments.bench", *(sys.argv[1:] if argv is None else argv)]),
        "machine": machine(),
        "steps": [{"step": s, "first_call_or_compile_s": f, "steady_s": b} for s, f, b in rows],
        **extra,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench.json").write_text(json.dumps(result, indent=1))
    m = result["machine"]
    lines = [
        f"Command: `{result['command']}`  ",
        f"Machine: {m['processor']}, {m['cpus']} CPUs, JAX {m['jax']} on {m['devices'][0]}",
        "",
        "| step | first call or compile (s) | steady (s) |",
        "|---|---|---|",
        *[f"| {s} | {'' if np.isnan(f) else f'{f:.2f}'} | {b:,.3f} |" for s, f, b in rows],
    ]
    if "core" in extra:
        lines += ["", f"Curves speed-up over the loop: {extra['core']['speedup_vs_loop']:,.0f}x."]
    if "ingest" in extra:
        i = extra["ingest"]
        lines += ["", "Ingest: " + ", ".join(f"{k} {v['MB_per_s']:.0f} MB/s ({v['rows_per_s'] / 1e6:.2f} M rows/s)" for k, v in i.items()) + "."]
    if "network" in extra:
        n = extra["network"]
        lines += ["", f"Default network: {n['parameters']:,} parameters, {n['inference_flops_per_window'] / 1e9:.2f} "
                  f"GFLOP per window forward, {n['train_step_flops'] / 1e9:.0f} GFLOP per train step; "
                  f"{n['windows_per_second']:.1f} windows/s."]
    (args.out / "bench.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
