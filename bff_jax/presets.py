"""Experiment settings: the paper's, a CPU-sized one, and a smoke test; and their command line."""

from __future__ import annotations

import argparse
import dataclasses
import json

import jax

from bff_jax.nets import NetConfig, tiny_config
from bff_jax.train import TrainConfig

PRESETS = ("paper", "cpu", "quick")


@dataclasses.dataclass(frozen=True)
class Settings:
    """Everything an experiment run depends on.

    Attributes:
      preset: the preset the rest started from.
      net, train: network and optimisation settings.
      resolutions: network input resolutions in m/px, one prior each.
      alpha: Dirichlet concentration.
      chunk: observations per curve step; max_n: the largest n (the whole
        dataset is added as the last point when it is smaller).
      fit_on: ATC models from the "test" day's first n observations (the
        paper's text) or the "train" day's (the published scripts).
      missing: metric policy for observations without a model.
      fig4_n: n of the BFF and FF panels of Fig. 4.
      grid_resolution: floor-field cell size in metres.
      data_parallel: train with the batch split over all devices
        (`bff_jax.parallel.data_mesh`).
    """

    preset: str
    net: NetConfig
    train: TrainConfig
    resolutions: tuple[float, ...] = (0.4, 0.8, 1.0)
    alpha: float = 5.0
    chunk: int = 2000
    max_n: int = 140_000
    fit_on: str = "test"
    missing: str = "uniform"
    fig4_n: int = 10_000
    grid_resolution: float = 1.0
    data_parallel: bool = False

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["net"] = self.net.to_dict()
        d["resolutions"] = list(self.resolutions)
        return d


def preset(name: str) -> Settings:
    if name == "paper":
        return Settings("paper", NetConfig(), TrainConfig())
    if name == "cpu":
        # About 0.3 s per step at batch 32 on 2 cores: 3 x 30 epochs of the
        # mall's ~1,450 cells in about 25 minutes.
        net = NetConfig(window=32, first_filters=16, growth=8, down_layers=(2,) * 4, bottleneck_layers=2, up_layers=(2,) * 4)
        return Settings("cpu", net, TrainConfig(epochs=30))
    if name == "quick":
        return Settings("quick", tiny_config(), TrainConfig(epochs=2, eval_batch=64), max_n=20_000, fig4_n=2000)
    raise ValueError(f"unknown preset {name!r}; choose from {', '.join(PRESETS)}")


def default_preset() -> tuple[str, str]:
    """(preset, reason): paper on a GPU or TPU, cpu otherwise."""
    platform = jax.default_backend()
    if platform in ("gpu", "tpu", "cuda", "rocm"):
        return "paper", f"JAX sees a {platform.upper()}: using the paper's settings"
    return "cpu", "JAX sees only a CPU: using the cpu preset (compact network, 30 epochs); --preset paper for the paper's"


def add_arguments(parser: argparse.ArgumentParser, training: bool = True):
    """Options shared by the experiment modules; every setting can be overridden."""
    parser.add_argument("--preset", choices=PRESETS, help="paper, cpu or quick (default: paper on GPU/TPU, else cpu)")
    parser.add_argument("--quick", action="store_const", const="quick", dest="preset", help="the same as --preset quick")
    parser.add_argument("--data-dir", help="folder in the published BFF layout (default: the embedded simulated scenes)")
    parser.add_argument("--out", help="results folder (default runs/<experiment>/)")
    parser.add_argument("--alpha", type=float)
    parser.add_argument("--chunk", type=int, help="observations per curve step (2000)")
    parser.add_argument("--max-n", type=int, help="largest n of the curves (140000)")
    parser.add_argument("--fig4-n", type=int, help="n of the BFF and FF panels of Fig. 4 (10000)")
    parser.add_argument("--missing", choices=("uniform", "skip", "zero"))
    parser.add_argument("--no-progress", action="store_true")
    if training:
        parser.add_argument("--resolutions", type=lambda s: tuple(float(v) for v in s.split(",")),
                            help="comma-separated input resolutions in m/px (0.4,0.8,1.0)")
        parser.add_argument("--epochs", type=int)
        parser.add_argument("--batch-size", type=int)
        parser.add_argument("--learning-rate", type=float)
        parser.add_argument("--seed", type=int)
        parser.add_argument("--centre-only-training", action="store_const", const=True, dest="centre_only",
                            help="train through the cropped up path (faster; batch statistics from the crops)")
        parser.add_argument("--data-parallel", action="store_const", const=True,
                            help="split each batch over all devices (batch size must divide over them)")
        parser.add_argument("--fit-on", choices=("test", "train"),
                            help="build the ATC models from the test day (default) or the training day")
        parser.add_argument("--net", type=json.loads, default=None,
                            help='JSON overrides of the network configuration, e.g. \'{"growth": 8}\'')


def settings_from_args(args) -> tuple[Settings, str]:
    """The settings the arguments ask for, and a line saying how the preset was chosen."""
    if args.preset:
        name, why = args.preset, f"preset {args.preset} (from the command line)"
    else:
        name, why = default_preset()
    s = preset(name)
    net_overrides = getattr(args, "net", None) or {}
    if net_overrides:
        try:
            s = dataclasses.replace(s, net=NetConfig(**(s.net.to_dict() | net_overrides)))
        except TypeError as err:
            raise ValueError(f"--net: {err}") from None
    train_overrides = {k: getattr(args, k, None) for k in ("epochs", "batch_size", "learning_rate", "seed", "centre_only")}
    train_overrides = {k: v for k, v in train_overrides.items() if v is not None}
    if train_overrides:
        s = dataclasses.replace(s, train=dataclasses.replace(s.train, **train_overrides))
    for key in ("resolutions", "alpha", "chunk", "max_n", "fit_on", "missing", "fig4_n", "data_parallel"):
        value = getattr(args, key, None)
        if value is not None:
            s = dataclasses.replace(s, **{key: value})
    if s.alpha < 0 or s.chunk < 1 or s.max_n < 0 or not s.resolutions or min(s.resolutions) <= 0:
        raise ValueError("alpha must be >= 0, chunk >= 1, max-n >= 0 and resolutions positive")
    return s, why
