"""The benchmark's network sections: train step and inference of the default network, and a profile."""

from __future__ import annotations

import collections
import functools
import gzip
import json
import re
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

from benchmarks.bench.measure import available_mb, row, timed
from bff_jax.prior import inference, nets, train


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
