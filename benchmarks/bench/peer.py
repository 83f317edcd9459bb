"""The network against its PyTorch twin (benchmarks/peer_torch.py), run by an interpreter that has torch."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import os
import subprocess
import sys
from pathlib import Path

import jax

from benchmarks.bench.measure import row, timed
from benchmarks.bench.network import compiled_train_step, inference_calls, random_pairs, timed_inference
from bff_jax.prior import nets, train

PEER_SCRIPT = Path(__file__).resolve().parents[1] / "peer_torch.py"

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
    """The twin's JSON (benchmarks/peer_torch.py) from `python` with environment `env`."""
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
    base, batch = nets.NetConfig(), 32
    rows, jax_times = _jax_rows(args, base, batch)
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
    peers = {}
    for label, peer_env in runs.items():
        try:
            peer = run_peer(python, base, batch, args.infer_batch, args.repeats, peer_env)
        except RuntimeError as err:  # keep the JAX rows measured above
            rows.append(row(f"PyTorch twin ({label}): not run, {str(err).splitlines()[0]}", *[float("nan")] * 3))
            return rows, extra | {"torch": None, "peer_error": str(err)}
        if peer["parameters"] != nets.parameter_count(base):
            raise RuntimeError(f"peer: the PyTorch twin has {peer['parameters']:,} parameters, not JAX's")
        peers[label] = peer
        rows += _torch_rows(peer, label, batch, args.infer_batch)
    same = peers["same environment"]
    extra |= {
        "torch": peers,
        "train_step_ratio": same["train_step_s"] / ours["train_step_s"],
        "inference_ratio": ours["whole_network_windows_per_s"] / same["inference_windows_per_s"],
    }
    if "default allocator" in peers:
        extra["train_step_ratio_default_allocator"] = peers["default allocator"]["train_step_s"] / ours["train_step_s"]
    return rows, extra


def _jax_rows(args, base: nets.NetConfig, batch: int) -> tuple[list[dict], dict]:
    """The JAX side under each convolution kernel: inference (centre-only, whole network) and a train step."""
    rows, jax_times = [], {}
    windows, _ = random_pairs(args.infer_batch, seed=1)
    for kernel in args.peer_kernels:
        net = dataclasses.replace(base, conv=kernel)
        # Inference first: prior maps are made in a process that has not trained.
        variables = nets.init_variables(net, jax.random.key(0))
        infer = {}
        for centre_only in (True, False):
            mode = "centre-only" if centre_only else "whole network"
            _, compile_s, infer_s, peak = timed_inference(net, variables, windows, centre_only, args.repeats)
            infer[mode] = args.infer_batch / infer_s
            step = f"JAX ({kernel}) inference, batch {args.infer_batch}, {mode}"
            rows.append(row(step, compile_s, infer_s, peak, windows_per_s=infer[mode]))
        compiled, compile_s, inputs = compiled_train_step(net, train.TrainConfig(batch_size=batch), batch)
        _, step_s, peak, _ = timed(functools.partial(compiled, *inputs), repeats=args.repeats)
        rows.append(row(f"JAX ({kernel}) train step, batch {batch}, whole windows", compile_s, step_s, peak))
        jax_times[kernel] = {
            "train_step_s": step_s,
            "windows_per_s": infer["centre-only"],
            "whole_network_windows_per_s": infer["whole network"],
        }
    return rows, jax_times


def _torch_rows(peer: dict, label: str, batch: int, infer_batch: int) -> list[dict]:
    note = f"torch {peer['torch']}, {peer['threads']} threads, {label}"
    nan = float("nan")
    return [
        row(
            f"PyTorch train step, batch {batch}, whole windows ({note})",
            peer["train_step_first_s"],
            peer["train_step_s"],
            nan,
        ),
        row(
            f"PyTorch inference, batch {infer_batch}, whole network ({note})",
            peer["inference_first_s"],
            peer["inference_s"],
            nan,
            windows_per_s=peer["inference_windows_per_s"],
        ),
    ]
