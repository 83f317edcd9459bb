"""The benchmark's data sections: machine limits, counts and curves, CSV ingest, a streamed pass."""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import bff_jax
from benchmarks.bench import numpy_curves
from benchmarks.bench.measure import (
    GRID,
    SIZE_STEP,
    PeakMemory,
    current_rss_mb,
    row,
    synthetic_observations,
    synthetic_priors,
    timed,
)
from bff_jax.heldout import heldout_curves
from bff_jax.io.tracks import Tracks, iter_curated_csv, write_curated_csv
from bff_jax.streaming import stream_curves


def bench_limits(args) -> tuple[list[dict], dict]:
    """Memory bandwidth (read + write of a 1 GB copy) and float32 matmul FLOP/s."""
    src = np.ones(args.bandwidth_bytes // 8)
    dst = np.empty_like(src)
    _, copy_s, peak, _ = timed(lambda: np.copyto(dst, src))
    bandwidth = 2 * src.nbytes / copy_s
    n = 4096
    a = jnp.ones((n, n), jnp.float32)
    matmul = jax.jit(lambda a: a @ a)
    first, mm_s, mm_peak, _ = timed(lambda: matmul(a))
    flops = 2 * n**3 / mm_s
    rows = [
        row(f"memory copy, {src.nbytes / 1e9:.1f} GB", float("nan"), copy_s, peak),
        row(f"float32 matmul {n}^3 (jitted)", first, mm_s, mm_peak),
    ]
    return rows, {"memory_bandwidth_GB_per_s": bandwidth / 1e9, "matmul_GFLOP_per_s": flops / 1e9}


def loop_seconds_per_observation(x, y, a, prior, n_sub: int) -> float:
    """Seconds per observation and model of a per-observation Python loop (one sample size)."""
    k = prior.shape[-1]
    width = 2 * np.pi / k
    t0 = time.perf_counter()
    total = 0.0
    for xi, yi, ai in zip(x[:n_sub], y[:n_sub], a[:n_sub]):
        r = int((yi - GRID.origin[1]) // GRID.resolution)
        c = int((xi - GRID.origin[0]) // GRID.resolution)
        b = int(((ai % (2 * np.pi)) + width / 2) // width) % k
        total += prior[r, c, b]
    return (time.perf_counter() - t0) / n_sub


def bench_core(args) -> tuple[list[dict], dict]:
    x, y, a = synthetic_observations(args.n_eval)
    priors = synthetic_priors()
    sizes = bff_jax.sample_sizes(args.n_fit, SIZE_STEP)
    fit = (x[: args.n_fit], y[: args.n_fit], a[: args.n_fit])

    first_c, best_c, peak_c, _ = timed(lambda: bff_jax.transition_counts(GRID, x, y, a))
    first_k, best_k, peak_k, curves = timed(
        lambda: bff_jax.likelihood_curves(GRID, fit, (x, y, a), sizes, priors, alpha=5.0)
    )
    n_models = len(curves.values)
    plain = {name: np.asarray(p) for name, p in priors.items()}
    _, best_np, peak_np, _ = timed(lambda: numpy_curves.likelihood_curves(GRID, fit, (x, y, a), sizes, plain, 5.0))
    held = heldout_timing(args, (x, y, a), plain)
    per_obs = loop_seconds_per_observation(x, y, a, np.asarray(priors["prior0"]), args.loop_subset)
    loop_total = per_obs * args.n_eval * len(sizes) * n_models
    rows = [
        row(f"counts of {args.n_eval:,} observations", first_c, best_c, peak_c),
        row(f"counts + full curves ({len(sizes)} sample sizes x {n_models} models)", first_k, best_k, peak_k),
        row(
            "the same curves in plain vectorised NumPy (bincounts, an einsum per model)", float("nan"), best_np, peak_np
        ),
        *held["rows"],
        row(
            f"per-observation Python loop, estimated for the same curves "
            f"({per_obs * 1e6:.2f} us per observation and model, {args.loop_subset:,} timed)",
            float("nan"),
            loop_total,
            float("nan"),
        ),
    ]
    extra = {
        "n_eval": args.n_eval,
        "n_sizes": len(sizes),
        "n_models": n_models,
        "loop_seconds_per_observation_and_model": per_obs,
        "speedup_vs_loop": loop_total / best_k,
        "speedup_vs_numpy": best_np / best_k,
        "heldout_speedup_vs_numpy": held["speedup"],
        "input_bytes": 3 * x.nbytes,
    }
    return rows, extra


def heldout_timing(args, evaluation, priors: dict) -> dict:
    """Held-out curves (L, log score, Brier; FF, smoothed FF, BFF at alpha 5 per prior) over people of 20
    observations each, jitted and in plain NumPy."""
    x, y, a = (v[: args.n_fit] for v in evaluation)
    person = np.arange(args.n_fit) // 20
    sizes = np.unique(np.linspace(0, person[-1] + 1, 71).astype(np.int64))
    pool = (x, y, a, person, np.arange(args.n_fit, dtype=np.float64))
    first, best, peak, _ = timed(
        lambda: heldout_curves(GRID, pool, evaluation, sizes, priors, alphas=(5.0,), fit_baseline=False)
    )
    _, best_eb, peak_eb, _ = timed(lambda: heldout_curves(GRID, pool, evaluation, sizes, priors, alphas=(5.0,)), 1)
    _, best_np, peak_np, _ = timed(
        lambda: numpy_curves.heldout_scores(GRID, (x, y, a), evaluation, sizes * 20, priors, 5.0)
    )
    what = f"{sizes.size} pool sizes x {len(priors) + 3} models, 3 scores, fixed alphas"
    return {
        "rows": [
            row(f"held-out curves, jitted ({what})", first, best, peak),
            row(f"the same held-out curves in plain NumPy ({what})", float("nan"), best_np, peak_np),
            row(
                "held-out curves, jitted, with the smoothed FF's empirical-Bayes fit at every size",
                float("nan"),
                best_eb,
                peak_eb,
            ),
        ],
        "speedup": best_np / best,
    }


def synthetic_tracks(n: int, seed: int) -> Tracks:
    x, y, a = synthetic_observations(n, seed)
    return Tracks(
        time=np.arange(n) * 0.04, person_id=np.arange(n) // 300, x=x, y=y, velocity=np.full(n, 1.2), motion_angle=a
    )


def bench_ingest(args) -> tuple[list[dict], dict]:
    """Reading the curated CSV format, plain and gzip, streamed in 16 MB blocks."""
    tracks = synthetic_tracks(args.ingest_rows, seed=2)
    n = len(tracks)
    rows, extra = [], {}
    with tempfile.TemporaryDirectory(dir=args.tmp) as tmp:
        for name in ("plain", "gzip"):
            path = Path(tmp) / ("obs.csv.gz" if name == "gzip" else "obs.csv")
            write_curated_csv(tracks, path, length_unit="mm")
            size = path.stat().st_size
            with PeakMemory() as peak:
                t0 = time.perf_counter()
                read = sum(len(chunk) for chunk in iter_curated_csv(path, "mm"))
                seconds = time.perf_counter() - t0
            if read != n:
                raise RuntimeError(f"ingest: read {read} of {n} rows")
            rows.append(
                row(f"ingest {name} CSV ({size / 1e6:.0f} MB on disk, {n:,} rows)", float("nan"), seconds, peak.mb)
            )
            extra[name] = {
                "bytes": size,
                "seconds": seconds,
                "MB_per_s": size / 1e6 / seconds,
                "rows_per_s": n / seconds,
            }
    return rows, extra


def write_repeated_csv(path: Path, block: Tracks, copies: int):
    """A curated CSV (mm) of `copies` consecutive copies of one block's rows (a benchmark's scratch file)."""
    one = write_curated_csv(block, path.with_name("block.csv"), length_unit="mm")
    with open(one, "rb") as f, open(path, "wb") as out:
        out.write(f.readline())
        body_start = f.tell()
        for _ in range(copies):
            f.seek(body_start)
            shutil.copyfileobj(f, out, 1 << 24)
    one.unlink()


def bench_stream(args) -> tuple[list[dict], dict]:
    """Counts and curves of a CSV 10x the paper's test day, streamed in 16 MB blocks."""
    copies = args.stream_rows // args.n_eval
    sizes = bff_jax.sample_sizes(args.n_fit, SIZE_STEP)
    priors = synthetic_priors()
    with tempfile.TemporaryDirectory(dir=args.tmp) as tmp:
        path = Path(tmp) / "big.csv"
        t0 = time.perf_counter()
        write_repeated_csv(path, synthetic_tracks(args.n_eval, seed=3), copies)
        write_s = time.perf_counter() - t0
        size = path.stat().st_size
        base_mb = current_rss_mb()
        with PeakMemory() as peak:
            t0 = time.perf_counter()
            curves, counts = stream_curves(iter_curated_csv(path, "mm"), GRID, sizes, priors, alpha=5.0)
            seconds = time.perf_counter() - t0
    if counts.n_observations != args.stream_rows:
        raise RuntimeError(f"stream: counted {counts.n_observations:,} of {args.stream_rows:,} rows")
    growth = peak.mb - base_mb
    bound = args.stream_bound_mb
    if growth > bound:
        raise RuntimeError(f"stream: memory grew by {growth:.0f} MB during the pass, over the {bound:.0f} MB bound")
    rows = [
        row(
            f"streamed counts + curves of a {size / 1e9:.1f} GB CSV ({args.stream_rows:,} rows, "
            f"{len(sizes)} sample sizes x {len(curves.values)} models)",
            float("nan"),
            seconds,
            peak.mb,
            rss_growth_mb=growth,
        )
    ]
    extra = {
        "rows": args.stream_rows,
        "bytes": size,
        "seconds": seconds,
        "MB_per_s": size / 1e6 / seconds,
        "rows_per_s": args.stream_rows / seconds,
        "write_seconds": write_s,
        "rss_before_mb": base_mb,
        "peak_rss_mb": peak.mb,
        "rss_growth_mb": growth,
        "bound_mb": bound,
        "bounded": True,
    }
    return rows, extra
