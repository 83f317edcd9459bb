"""The benchmark's results as Markdown."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bff_jax.tables import markdown_table


def markdown(result: dict) -> str:
    m = result["machine"]
    lines = [
        f"Sections: {', '.join(result['config']['sections'])}  ",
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
    for name, paragraph in PARAGRAPHS.items():
        if name in result:
            lines += ["", paragraph(result[name])]
    return "\n".join(lines) + "\n"


def _limits(lim: dict) -> str:
    return (
        f"Limits: memory bandwidth {lim['memory_bandwidth_GB_per_s']:.1f} GB/s (copy, read + write), "
        f"float32 matmul {lim['matmul_GFLOP_per_s']:.0f} GFLOP/s."
    )


def _ingest(i: dict) -> str:
    rates = ", ".join(f"{k} {v['MB_per_s']:.0f} MB/s ({v['rows_per_s'] / 1e6:.2f} M rows/s)" for k, v in i.items())
    return f"Ingest: {rates}."


def _stream(s: dict) -> str:
    return (
        f"Stream: {s['rows']:,} rows, {s['bytes'] / 1e9:.1f} GB in {s['seconds']:.0f} s "
        f"({s['MB_per_s']:.0f} MB/s); memory grew by {s['rss_growth_mb']:.0f} MB during the pass "
        f"(bound {s['bound_mb']:.0f} MB, checked)."
    )


def _profile(p: dict) -> str:
    layers = [[r["layer"], r["direction"], f"{r['seconds']:.3f}"] for r in p["layers"][:12]]
    kinds = [[r["kind"], f"{r['seconds']:.3f}"] for r in p["operation_kinds"][:8]]
    return "\n".join(
        [
            f"Profile of the batch-32 centre-only train step ({p['traced_step_s']:.2f} s traced), top layers:",
            "",
            markdown_table(["layer", "direction", "s"], layers).rstrip(),
            "",
            markdown_table(["XLA operation kind", "s"], kinds).rstrip(),
        ]
    )


def _cli(c: dict) -> str:
    return (
        f"Command line: `import bff_jax` {c['import_bff_jax_s']:.2f} s, `bff --help` {c['bff_help_s']:.2f} s "
        f"(JAX {'loaded' if c['help_loads_jax'] else 'not loaded'}); `bff prior --map {Path(c['prior_map']).name}` "
        f"cold {c['prior_cold_s']:.2f} s, warm {c['prior_warm_s']:.2f} s "
        f"({100 * c['warm_over_cold']:.0f} % of cold; medians of {len(c['prior_runs']['cold'])})."
    )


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


PARAGRAPHS = {
    "limits": _limits,
    "core": lambda core: f"Curves speed-up over the loop: {core['speedup_vs_loop']:,.0f}x.",
    "ingest": _ingest,
    "stream": _stream,
    "network": lambda net: (
        f"Default network: {net['parameters']:,} parameters; the xla_mb field of bench.json is "
        "XLA's own buffer total per step."
    ),
    "peer": peer_summary,
    "profile": _profile,
    "cli": _cli,
}
