"""The default FC-DenseNet written in PyTorch, timed on the CPU: the bench's `peer` section runs this.

python benchmarks/peer_torch.py --config '<NetConfig as JSON>' [--batch 32] [--infer-batch 4]
    [--infer-calls N] [--repeats 3]

Needs only torch and NumPy (never the project's own environment: `make
peer-env` builds `.venv-peer` for it). The layers, channels, input size,
loss (MSE of the centre pixel's softmax), optimiser (Adam), dropout, batch
norm and augmentation (flips and quarter turns) are those of
`bff_jax.prior.nets.FCDenseNet` and `bff_jax.prior.train.make_train_step`,
so the two frameworks time the same work. Prints one JSON object: the
parameter count (checked against JAX's by the caller), the best train-step
and inference seconds after warm-up, and torch's version and threads.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
import torch
from torch import nn


def norm_relu_conv(channels_in: int, channels_out: int, kernel: int, dropout: float) -> nn.Sequential:
    """BatchNorm -> ReLU -> SAME convolution -> channel dropout, as the JAX network's dense layers."""
    return nn.Sequential(
        nn.BatchNorm2d(channels_in, momentum=0.1, eps=1e-5),
        nn.ReLU(),
        nn.Conv2d(channels_in, channels_out, kernel, padding=kernel // 2),
        nn.Dropout2d(dropout),
    )


class DenseBlock(nn.Module):
    def __init__(self, channels: int, layers: int, growth: int, dropout: float):
        super().__init__()
        self.layers = nn.ModuleList(norm_relu_conv(channels + i * growth, growth, 3, dropout) for i in range(layers))

    def forward(self, x):
        new = []
        for layer in self.layers:
            out = layer(x)
            new.append(out)
            x = torch.cat([x, out], dim=1)
        return x, torch.cat(new, dim=1)


class TransitionUp(nn.Module):
    """2x nearest upsampling, 3x3 convolution, ReLU (the "nearest" upsampling of NetConfig)."""

    def __init__(self, channels: int):
        super().__init__()
        self.conv = nn.Conv2d(channels, channels, 3, padding=1)

    def forward(self, x):
        return torch.relu(self.conv(nn.functional.interpolate(x, scale_factor=2, mode="nearest")))


class FCDenseNet(nn.Module):
    """(B, 1, window, window) -> (B, k, window, window) probabilities."""

    def __init__(self, config: dict):
        super().__init__()
        if config.get("upsampling", "nearest") != "nearest":
            raise ValueError("peer_torch: only the 'nearest' upsampling is written")
        growth, dropout = config["growth"], config["dropout"]
        self.first = nn.Conv2d(1, config["first_filters"], 3, padding=1)
        channels = config["first_filters"]
        self.down, self.transitions, skips = nn.ModuleList(), nn.ModuleList(), []
        for layers in config["down_layers"]:
            self.down.append(DenseBlock(channels, layers, growth, dropout))
            channels += layers * growth
            skips.append(channels)
            self.transitions.append(norm_relu_conv(channels, channels, 1, dropout))
        self.bottleneck = DenseBlock(channels, config["bottleneck_layers"], growth, dropout)
        new = config["bottleneck_layers"] * growth
        self.ups, self.up = nn.ModuleList(), nn.ModuleList()
        for layers, skip in zip(config["up_layers"], reversed(skips)):
            self.ups.append(TransitionUp(new))
            self.up.append(DenseBlock(new + skip, layers, growth, dropout))
            last_channels = new + skip + layers * growth
            new = layers * growth
        self.last = nn.Conv2d(last_channels, config["k"], 1)

    def forward(self, x):
        x = self.first(x)
        skips = []
        for block, transition in zip(self.down, self.transitions):
            x, _ = block(x)
            skips.append(x)
            x = nn.functional.max_pool2d(transition(x), 2)
        _, new = self.bottleneck(x)
        for up, block, skip in zip(self.ups, self.up, reversed(skips)):
            x, new = block(torch.cat([up(new), skip], dim=1))
        return torch.softmax(self.last(x), dim=1)


def augment(windows, targets, generator):
    """Random flips and a quarter turn per sample, direction bins permuted to match (as `bff_jax.prior.augment`)."""
    b, k = targets.shape
    flip_x = torch.rand(b, generator=generator) < 0.5
    flip_y = torch.rand(b, generator=generator) < 0.5
    turns = torch.randint(0, 4, (b,), generator=generator)
    windows = torch.where(flip_x[:, None, None, None], windows.flip(3), windows)
    windows = torch.where(flip_y[:, None, None, None], windows.flip(2), windows)
    turned = [windows] + [torch.rot90(windows, -q, dims=(2, 3)) for q in (1, 2, 3)]
    windows = sum(torch.where((turns == q)[:, None, None, None], w, 0.0) for q, w in enumerate(turned))
    j = (torch.arange(k)[None, :] - turns[:, None] * (k // 4)) % k
    j = torch.where(flip_y[:, None], (-j) % k, j)
    j = torch.where(flip_x[:, None], (k // 2 - j) % k, j)
    return windows, torch.gather(targets, 1, j)


def best_of(fn, repeats: int) -> tuple[float, float]:
    """(first call seconds, best of `repeats` later calls)."""
    t0 = time.perf_counter()
    fn()
    first = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return first, best


def measure(config: dict, batch: int, infer_batch: int, repeats: int, infer_calls: int | None = None) -> dict:
    """Train-step and inference times; each inference repeat is `infer_calls` calls (None: at least 64 windows)."""
    if infer_calls is None:  # the bench passes its own count (bench.inference_calls); this file imports no bff_jax
        infer_calls = -(-64 // infer_batch)
    if min(batch, infer_batch, repeats, infer_calls) < 1:
        raise ValueError(
            f"batch, infer_batch, repeats and infer_calls must be at least 1, got "
            f"{batch}, {infer_batch}, {repeats}, {infer_calls}"
        )
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    window, centre = config["window"], config["window"] // 2
    model = FCDenseNet(config)
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    windows = torch.from_numpy((rng.random((batch, 1, window, window)) < 0.3).astype(np.float32))
    targets = torch.from_numpy(rng.dirichlet(np.ones(config["k"]), batch).astype(np.float32))
    generator = torch.Generator().manual_seed(0)

    def train_step():
        model.train()
        x, y = augment(windows, targets, generator)
        optimiser.zero_grad(set_to_none=True)
        loss = torch.mean((model(x)[:, :, centre, centre] - y) ** 2)
        loss.backward()
        optimiser.step()

    infer_windows = torch.from_numpy((rng.random((infer_batch, 1, window, window)) < 0.3).astype(np.float32))

    def infer(calls: int):
        model.eval()
        with torch.inference_mode():
            for _ in range(calls):
                model(infer_windows)[:, :, centre, centre].numpy()

    train_first, train_best = best_of(train_step, repeats)
    infer_first = best_of(lambda: infer(1), 0)[0]
    infer_best = best_of(lambda: infer(infer_calls), repeats)[1] / infer_calls
    return {
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "parameters": sum(p.numel() for p in model.parameters()),
        "train_step_first_s": train_first,
        "train_step_s": train_best,
        "inference_first_s": infer_first,
        "inference_s": infer_best,
        "inference_windows_per_s": infer_batch / infer_best,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", required=True, help="the network's NetConfig.to_dict() as JSON")
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--infer-batch", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--infer-calls", type=int, default=None, help="inference calls per timed repeat (default: 64 windows)"
    )
    parser.add_argument("--threads", type=int, default=os.cpu_count())
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    print(json.dumps(measure(json.loads(args.config), args.batch, args.infer_batch, args.repeats, args.infer_calls)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
