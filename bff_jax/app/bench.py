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
peer: the same network written in PyTorch (experiments/peer_torch.py, run by
an interpreter that has torch, never this project's) against this one, in
the same run: batch-32 train step on whole windows and whole-network
inference, and this network under each convolution kernel (NetConfig.conv).
Every step's peak resident memory is measured (Linux: VmHWM, reset before it).
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import functools
import gzip
import importlib.metadata
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import bff_jax
from bff_jax._files import atomic_path
from bff_jax._system import available_bytes, proc_mb
from bff_jax.io.tracks import Tracks, iter_curated_csv, write_curated_csv
from bff_jax.prior import inference, nets, prior_maps, train
from bff_jax.prior.conv import CONV_KERNELS
from bff_jax.streaming import stream_curves
from bff_jax.tables import markdown_table

GRID = bff_jax.Grid((-42.0, -40.0), 1.0, (60, 100))
SIZE_STEP = 2000


@dataclasses.dataclass(frozen=True)
class BenchOptions:
    """What the benchmark measures, and how big.

    Attributes:
      sections: which sections to run, in order (limits, core, ingest, stream, network, profile).
      ingest_rows: rows of the ingest files.
      n_eval: observations of the core evaluation set.
      n_fit: observations the models are built from (<= n_eval).
      stream_rows: rows of the streamed file (a multiple of n_eval).
      stream_bound_mb: allowed memory growth during the streamed pass, MB.
      loop_subset: observations timed in the per-observation Python loop.
      train_batches: batch sizes of the train-step rows.
      infer_batch: windows per inference call (prior maps' CPU default).
      repeats: timed calls after the first; the best is reported.
      bandwidth_bytes: size of the memory-bandwidth copy.
      tmp: folder for the benchmark's temporary files (default: the system's).
      peer_python: the interpreter that runs the PyTorch twin; "" takes this one
        if it can import torch, else .venv-peer/bin/python (`make peer-env`).
      peer_kernels: the NetConfig.conv choices timed in the peer section.
    """

    sections: tuple[str, ...] = ("limits", "core", "ingest", "stream", "network", "profile")
    ingest_rows: int = 2_000_000
    n_eval: int = 8_500_000
    n_fit: int = 140_000
    stream_rows: int = 85_000_000
    stream_bound_mb: float = 1000.0
    loop_subset: int = 200_000
    train_batches: tuple[int, ...] = (32, 256)
    infer_batch: int = prior_maps.CPU_BATCH_PER_DEVICE
    repeats: int = 3
    bandwidth_bytes: int = 1 << 30
    tmp: str | None = None
    peer_python: str = ""
    peer_kernels: tuple[str, ...] = ("narrow", "cpu", "xla")

    def __post_init__(self):
        unknown = set(self.sections) - set(SECTIONS)
        if unknown or not self.sections:
            raise ValueError(f"sections: unknown {sorted(unknown)}; choose from {', '.join(SECTIONS)}")
        if not 0 < self.n_fit <= self.n_eval:
            raise ValueError(f"n_fit {self.n_fit} must be in 1..n_eval ({self.n_eval})")
        if self.stream_rows < self.n_eval or self.stream_rows % self.n_eval:
            raise ValueError(f"stream_rows {self.stream_rows:,} must be a multiple of n_eval ({self.n_eval:,})")
        if self.infer_batch < 1 or self.repeats < 1:
            raise ValueError(f"infer_batch ({self.infer_batch}) and repeats ({self.repeats}) must be at least 1")
        bad = [k for k in self.peer_kernels if k not in CONV_KERNELS]
        if bad or not self.peer_kernels:
            raise ValueError(f"peer_kernels: unknown {bad}; choose from {', '.join(CONV_KERNELS)}")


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
    per_obs = loop_seconds_per_observation(x, y, a, np.asarray(priors["prior0"]), args.loop_subset)
    loop_total = per_obs * args.n_eval * len(sizes) * n_models
    rows = [
        row(f"counts of {args.n_eval:,} observations", first_c, best_c, peak_c),
        row(f"counts + full curves ({len(sizes)} sample sizes x {n_models} models)", first_k, best_k, peak_k),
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
        "input_bytes": 3 * x.nbytes,
    }
    return rows, extra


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


def flops(compiled) -> float:
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return float(cost.get("flops", float("nan")))


def xla_bytes(compiled) -> float:
    """Arguments, outputs and temporaries of a compiled function, MB (XLA's buffer assignment)."""
    m = compiled.memory_analysis()
    return (m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes - m.alias_size_in_bytes) / 1e6


def random_pairs(batch: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    windows = (rng.random((batch, 64, 64, 1)) < 0.3).astype(np.float32)
    return windows, rng.dirichlet(np.ones(8), batch).astype(np.float32)


def compiled_train_step(net, cfg, batch):
    state = train.create_state(net, cfg)
    windows, targets = random_pairs(batch)
    t0 = time.perf_counter()
    compiled = jax.jit(train.make_train_step(net, cfg)).lower(state, windows, targets).compile()
    return compiled, time.perf_counter() - t0, (state, windows, targets)


INFER_WINDOWS_PER_TIMING = 64


def inference_calls(batch: int) -> int:
    """Calls per timed inference repeat: at least 64 windows, so one repeat of a small batch is not one short call."""
    return -(-INFER_WINDOWS_PER_TIMING // batch)


def timed_inference(net, variables, windows, centre_only: bool, repeats: int):
    """(compiled predict, compile seconds, best seconds per call, peak MB) of prior inference on `windows`.

    Each timed repeat runs `inference_calls(batch)` calls back to back.
    """
    t0 = time.perf_counter()
    compiled = jax.jit(inference.make_predict(net, centre_only=centre_only)).lower(variables, windows).compile()
    compile_s = time.perf_counter() - t0
    calls = inference_calls(windows.shape[0])

    def run():
        return [compiled(variables, windows) for _ in range(calls)]

    _, seconds, peak, _ = timed(run, repeats=repeats)
    return compiled, compile_s, seconds / calls, peak


def bench_network(args) -> tuple[list[dict], dict]:
    net = nets.NetConfig()
    rows, extra = [], {"parameters": nets.parameter_count(net)}
    for batch in args.train_batches:
        for centre_only in (False, True):
            cfg = train.TrainConfig(batch_size=batch, centre_only=centre_only)
            compiled, compile_s, inputs = compiled_train_step(net, cfg, batch)
            mode = "centre-only" if centre_only else "whole windows"
            needs, free = xla_bytes(compiled), available_mb()
            if needs > 0.6 * free:  # XLA's total undercounts the process's peak
                rows.append(
                    row(
                        f"train step, batch {batch}, {mode}: not run, XLA needs {needs / 1e3:.1f} GB "
                        f"of buffers, {free / 1e3:.1f} GB available",
                        compile_s,
                        float("nan"),
                        float("nan"),
                        xla_mb=needs,
                        gflop=flops(compiled) / 1e9,
                    )
                )
                continue
            _, step_s, peak, _ = timed(functools.partial(compiled, *inputs), repeats=args.repeats)
            rows.append(
                row(
                    f"train step, batch {batch}, {mode}",
                    compile_s,
                    step_s,
                    peak,
                    xla_mb=needs,
                    gflop=flops(compiled) / 1e9,
                )
            )
    variables = nets.init_variables(net, jax.random.key(0))
    windows, _ = random_pairs(args.infer_batch, seed=1)
    for centre_only in (True, False):
        compiled, compile_s, predict_s, peak = timed_inference(net, variables, windows, centre_only, args.repeats)
        mode = "centre-only" if centre_only else "whole network"
        rows.append(
            row(
                f"prior-map inference, batch {args.infer_batch}, {mode}",
                compile_s,
                predict_s,
                peak,
                xla_mb=xla_bytes(compiled),
                gflop=flops(compiled) / 1e9,
                windows_per_s=args.infer_batch / predict_s,
            )
        )
    return rows, extra


PEER_SCRIPT = Path(__file__).resolve().parents[2] / "experiments" / "peer_torch.py"
PEER_VENV_PYTHON = PEER_SCRIPT.parents[1] / ".venv-peer" / "bin" / "python"
PEER_TIMEOUT_S = 1800


def peer_interpreter(given: str) -> str | None:
    """The interpreter for the PyTorch twin: `given`, else this one if it has torch, else .venv-peer's; None if none."""
    if given:
        return given
    import importlib.util

    if importlib.util.find_spec("torch") is not None:
        return sys.executable
    return str(PEER_VENV_PYTHON) if PEER_VENV_PYTHON.exists() else None


def run_peer(python: str, net: nets.NetConfig, batch: int, infer_batch: int, repeats: int, env: dict) -> dict:
    """The twin's JSON (experiments/peer_torch.py) from `python` with environment `env`."""
    command = [python, str(PEER_SCRIPT), "--config", json.dumps(net.architecture())]
    command += ["--batch", str(batch), "--infer-batch", str(infer_batch), "--repeats", str(repeats)]
    command += ["--infer-calls", str(inference_calls(infer_batch))]
    try:
        done = subprocess.run(command, capture_output=True, text=True, env=env, timeout=PEER_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise RuntimeError(f"peer: {python} {PEER_SCRIPT.name} did not run: {err}") from err
    if done.returncode:
        raise RuntimeError(f"peer: {python} {PEER_SCRIPT.name} failed:\n{done.stderr.strip()[-2000:]}")
    for line in reversed(done.stdout.strip().splitlines()):
        with contextlib.suppress(json.JSONDecodeError):
            result = json.loads(line)
            if isinstance(result, dict):
                return result
    raise RuntimeError(f"peer: {PEER_SCRIPT.name} printed no JSON object; stdout ends {done.stdout[-500:]!r}")


def bench_peer(args) -> tuple[list[dict], dict]:
    """This network (each of args.peer_kernels) against its PyTorch twin: batch-32 train step and inference."""
    base = nets.NetConfig()
    batch = 32
    rows, jax_times = [], {}
    windows, _ = random_pairs(args.infer_batch, seed=1)
    for kernel in args.peer_kernels:
        net = dataclasses.replace(base, conv=kernel)
        # Inference first: prior maps are made in a process that has not trained.
        variables = nets.init_variables(net, jax.random.key(0))
        infer = {}
        for centre_only in (True, False):
            mode = "centre-only" if centre_only else "whole network"
            _, predict_compile, infer_s, infer_peak = timed_inference(
                net, variables, windows, centre_only, args.repeats
            )
            infer[mode] = args.infer_batch / infer_s
            rows.append(
                row(
                    f"JAX ({kernel}) inference, batch {args.infer_batch}, {mode}",
                    predict_compile,
                    infer_s,
                    infer_peak,
                    windows_per_s=infer[mode],
                )
            )
        compiled, compile_s, inputs = compiled_train_step(net, train.TrainConfig(batch_size=batch), batch)
        _, step_s, peak, _ = timed(functools.partial(compiled, *inputs), repeats=args.repeats)
        rows.append(row(f"JAX ({kernel}) train step, batch {batch}, whole windows", compile_s, step_s, peak))
        jax_times[kernel] = {
            "train_step_s": step_s,
            "windows_per_s": infer["centre-only"],
            "whole_network_windows_per_s": infer["whole network"],
        }
    extra: dict = {"batch": batch, "infer_batch": args.infer_batch, "jax": jax_times}
    ours = jax_times[args.peer_kernels[0]]
    extra |= {"kernel": args.peer_kernels[0], "windows_per_s": ours["windows_per_s"]}
    python = peer_interpreter(args.peer_python)
    if python is None:
        rows.append(
            row(
                "PyTorch twin: not run, torch not importable here and no .venv-peer (make peer-env)",
                *[float("nan")] * 3,
            )
        )
        return rows, extra | {"torch": None}
    env = dict(os.environ)
    runs = {"same environment": env}
    if env.get("GLIBC_TUNABLES"):
        runs["default allocator"] = {k: v for k, v in env.items() if k != "GLIBC_TUNABLES"}
    peers, parameters = {}, nets.parameter_count(base)
    for label, peer_env in runs.items():
        try:
            peer = run_peer(python, base, batch, args.infer_batch, args.repeats, peer_env)
        except RuntimeError as err:  # keep the JAX rows measured above
            rows.append(row(f"PyTorch twin ({label}): not run, {str(err).splitlines()[0]}", *[float("nan")] * 3))
            return rows, extra | {"torch": None, "peer_error": str(err)}
        if peer["parameters"] != parameters:
            raise RuntimeError(f"peer: the PyTorch twin has {peer['parameters']:,} parameters, JAX's {parameters:,}")
        peers[label] = peer
        note = f"torch {peer['torch']}, {peer['threads']} threads, {label}"
        rows.append(
            row(
                f"PyTorch train step, batch {batch}, whole windows ({note})",
                peer["train_step_first_s"],
                peer["train_step_s"],
                float("nan"),
            )
        )
        rows.append(
            row(
                f"PyTorch inference, batch {args.infer_batch}, whole network ({note})",
                peer["inference_first_s"],
                peer["inference_s"],
                float("nan"),
                windows_per_s=peer["inference_windows_per_s"],
            )
        )
    same = peers["same environment"]
    extra |= {
        "torch": peers,
        "train_step_ratio": same["train_step_s"] / ours["train_step_s"],
        "inference_ratio": ours["whole_network_windows_per_s"] / same["inference_windows_per_s"],
    }
    if "default allocator" in peers:
        extra["train_step_ratio_default_allocator"] = peers["default allocator"]["train_step_s"] / ours["train_step_s"]
    return rows, extra


def _op_metadata(hlo_text: str) -> dict[str, str]:
    """HLO instruction name -> its op_name metadata (the JAX/Flax call path)."""
    names = {}
    for match in re.finditer(r"^\s*(?:ROOT )?%?([\w.\-]+) = [^\n]*?op_name=\"([^\"]*)\"", hlo_text, re.M):
        names[match.group(1)] = match.group(2)
    return names


def _layer_of(op_name: str) -> tuple[str, str]:
    """(layer, 'forward' or 'backward') from a JAX op_name such as jit(f)/transpose(jvp(FCDenseNet))/DenseBlock_3/..."""
    direction = "backward" if "transpose(" in op_name else "forward"
    parts = [p for p in op_name.split("/") if re.match(r"^(DenseBlock|TransitionDown|TransitionUp|Conv)_\d+$", p)]
    return (parts[0] if parts else "(optimizer, loss, augmentation)"), direction


def bench_profile(args) -> tuple[list[dict], dict]:
    """The batch-32 train step (centre-only) traced once: time per layer and per XLA operation kind."""
    net = nets.NetConfig()
    cfg = train.TrainConfig(batch_size=32, centre_only=True)
    compiled, _, inputs = compiled_train_step(net, cfg, 32)
    jax.block_until_ready(compiled(*inputs))
    meta = _op_metadata(compiled.as_text())
    with tempfile.TemporaryDirectory(dir=args.tmp) as tmp:
        t0 = time.perf_counter()
        with jax.profiler.trace(tmp, create_perfetto_trace=True):
            jax.block_until_ready(compiled(*inputs))
        traced_s = time.perf_counter() - t0
        trace = next(Path(tmp).rglob("*.trace.json.gz"))
        events = json.loads(gzip.decompress(trace.read_bytes()))["traceEvents"]
    per_layer: collections.Counter[tuple[str, str]] = collections.Counter()
    per_kind: collections.Counter[str] = collections.Counter()
    for e in events:
        op = e.get("args", {}).get("hlo_op") if e.get("ph") == "X" else None
        if op is None or "dur" not in e:
            continue
        per_layer[_layer_of(meta.get(op, ""))] += e["dur"] / 1e6
        per_kind[re.sub(r"[.\d]+$", "", op)] += e["dur"] / 1e6
    layers = [{"layer": layer, "direction": d, "seconds": s} for (layer, d), s in per_layer.most_common()]
    kinds = [{"kind": kind, "seconds": s} for kind, s in per_kind.most_common()]
    return [], {"traced_step_s": traced_s, "layers": layers, "operation_kinds": kinds}


SECTIONS = {
    "limits": bench_limits,
    "core": bench_core,
    "ingest": bench_ingest,
    "stream": bench_stream,
    "network": bench_network,
    "profile": bench_profile,
    "peer": bench_peer,
}


def markdown(result: dict) -> str:
    m = result["machine"]
    lines = [
        f"Command: `{result['command']}`  ",
        f"Machine: {m['processor']}, {m['cpus']} CPUs; Python {m['python']}, JAX {m['jax']}, NumPy {m['numpy']}; "
        f"devices {', '.join(m['devices'])}  ",
        f"Environment: XLA_FLAGS `{m.get('xla_flags') or '(unset)'}`, "
        f"GLIBC_TUNABLES `{m.get('glibc_tunables') or '(unset)'}`",
        "",
    ]
    steps = []
    for r in result["steps"]:
        first = "" if np.isnan(r["first_call_or_compile_s"]) else f"{r['first_call_or_compile_s']:.2f}"
        peak = "" if np.isnan(r["peak_rss_mb"]) else f"{r['peak_rss_mb']:,.0f}"
        note = f" ({r['windows_per_s']:.1f} windows/s)" if "windows_per_s" in r else ""
        steady = "" if np.isnan(r["steady_s"]) else f"{r['steady_s']:,.3f}"
        steps.append([r["step"], first, steady + note, peak])
    lines.append(markdown_table(["step", "first call or compile (s)", "steady (s)", "peak RSS (MB)"], steps).rstrip())
    if "limits" in result:
        lim = result["limits"]
        lines += [
            "",
            f"Limits: memory bandwidth {lim['memory_bandwidth_GB_per_s']:.1f} GB/s (copy, read + write), "
            f"float32 matmul {lim['matmul_GFLOP_per_s']:.0f} GFLOP/s.",
        ]
    if "core" in result:
        lines += ["", f"Curves speed-up over the loop: {result['core']['speedup_vs_loop']:,.0f}x."]
    if "ingest" in result:
        i = result["ingest"]
        lines += [
            "",
            "Ingest: "
            + ", ".join(f"{k} {v['MB_per_s']:.0f} MB/s ({v['rows_per_s'] / 1e6:.2f} M rows/s)" for k, v in i.items())
            + ".",
        ]
    if "stream" in result:
        s = result["stream"]
        lines += [
            "",
            f"Stream: {s['rows']:,} rows, {s['bytes'] / 1e9:.1f} GB in {s['seconds']:.0f} s "
            f"({s['MB_per_s']:.0f} MB/s); memory grew by {s['rss_growth_mb']:.0f} MB during the pass "
            f"(bound {s['bound_mb']:.0f} MB, checked).",
        ]
    if "network" in result:
        lines += [
            "",
            f"Default network: {result['network']['parameters']:,} parameters; the xla_mb field of "
            "bench.json is XLA's own buffer total per step.",
        ]
    if "peer" in result:
        lines += ["", peer_summary(result["peer"])]
    if "profile" in result:
        p = result["profile"]
        layers = [[r["layer"], r["direction"], f"{r['seconds']:.3f}"] for r in p["layers"][:12]]
        kinds = [[r["kind"], f"{r['seconds']:.3f}"] for r in p["operation_kinds"][:8]]
        lines += [
            "",
            f"Profile of the batch-32 centre-only train step ({p['traced_step_s']:.2f} s traced), top layers:",
            "",
            markdown_table(["layer", "direction", "s"], layers).rstrip(),
            "",
            markdown_table(["XLA operation kind", "s"], kinds).rstrip(),
        ]
    return "\n".join(lines) + "\n"


def peer_summary(peer: dict) -> str:
    """One paragraph: the ratios against the PyTorch twin, or why there are none."""
    ours = f"JAX ({peer['kernel']}) prior-map inference {peer['windows_per_s']:.1f} windows/s (centre-only)"
    if peer.get("peer_error"):
        return f"Peer: {ours}; the PyTorch twin failed: {peer['peer_error'].splitlines()[0]}"
    if peer.get("torch") is None:
        return f"Peer: {ours}; the PyTorch twin did not run (no torch: `make peer-env`)."
    text = (
        f"Peer: {ours}. PyTorch train step / JAX train step = {peer['train_step_ratio']:.2f} "
        f"(>= 1 means JAX is as fast or faster); whole-network inference JAX / PyTorch = {peer['inference_ratio']:.2f}"
    )
    if "train_step_ratio_default_allocator" in peer:
        ratio = peer["train_step_ratio_default_allocator"]
        text += f"; PyTorch without GLIBC_TUNABLES (this process keeps it) / JAX is {ratio:.2f}"
    return text + "."


def run(options: BenchOptions, out: str | Path, command: str) -> dict:
    """Run the chosen sections, writing bench.json and bench.md to `out` after each; returns the result."""
    out = Path(out)
    result: dict = {"command": command, "machine": machine(), "steps": []}
    out.mkdir(parents=True, exist_ok=True)
    for name in options.sections:
        print(f"bench: {name}", flush=True)
        rows, extra = SECTIONS[name](options)
        result["steps"] += rows
        result[name] = extra
        write_results(result, out)  # after every section, so a later failure keeps what was measured
    print(markdown(result))
    return result


def write_results(result: dict, out: Path):
    for name, content in (("bench.json", json.dumps(result, indent=1)), ("bench.md", markdown(result))):
        with atomic_path(out / name) as tmp:
            tmp.write_text(content)
