"""bench's configuration: which sections run, and how big their inputs are."""

from __future__ import annotations

import dataclasses

from bff_jax.errors import ConfigError
from bff_jax.prior import prior_maps
from bff_jax.prior.conv import CONV_KERNELS

SECTIONS = ("limits", "core", "ingest", "stream", "network", "profile", "peer", "cli", "predict")


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config:
    """What the benchmark measures, and how big.

    Attributes:
      sections: which sections to run, in order (limits, core, ingest, stream, network, profile, peer, cli,
        predict).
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
      predict_people: people of the prediction section (THÖR3's 90).
    """

    sections: tuple[str, ...] = ("limits", "core", "ingest", "stream", "network", "profile", "cli", "predict")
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
    predict_people: int = 90

    def __post_init__(self):
        unknown = set(self.sections) - set(SECTIONS)
        if unknown or not self.sections:
            raise ConfigError(f"sections: unknown {sorted(unknown)}; choose from {', '.join(SECTIONS)}")
        if not 0 < self.n_fit <= self.n_eval:
            raise ConfigError(f"n_fit {self.n_fit} must be in 1..n_eval ({self.n_eval})")
        if self.stream_rows < self.n_eval or self.stream_rows % self.n_eval:
            raise ConfigError(f"stream_rows {self.stream_rows:,} must be a multiple of n_eval ({self.n_eval:,})")
        if self.infer_batch < 1 or self.repeats < 1:
            raise ConfigError(f"infer_batch ({self.infer_batch}) and repeats ({self.repeats}) must be at least 1")
        bad = [k for k in self.peer_kernels if k not in CONV_KERNELS]
        if bad or not self.peer_kernels:
            raise ConfigError(f"peer_kernels: unknown {bad}; choose from {', '.join(CONV_KERNELS)}")


DEFAULT_PRESET = "default"


def presets() -> dict[str, Config]:
    """default: the paper's scale (the numbers in benchmarks/README.md); test: tiny inputs, for the test suite."""
    test = Config(
        sections=("core", "ingest", "stream", "cli"),
        ingest_rows=2000,
        n_eval=20_000,
        n_fit=4000,
        stream_rows=40_000,
        loop_subset=500,
        repeats=1,
        bandwidth_bytes=1 << 20,
    )
    return {"default": Config(), "test": test}
