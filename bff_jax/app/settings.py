"""Experiment settings: the paper's, a CPU-sized one and a smoke test, validated however they are built."""

from __future__ import annotations

import argparse
import dataclasses
import math
from typing import Literal, get_args

import jax

from bff_jax.app import config
from bff_jax.io.tracks import DEFAULT_MIN_SPEED
from bff_jax.likelihood import FITTED_ALPHAS, MISSING_POLICIES, Alpha, Missing
from bff_jax.prior.nets import NetConfig, tiny_config
from bff_jax.prior.train import TrainConfig

Preset = Literal["paper", "cpu", "quick"]
PRESETS: tuple[str, ...] = get_args(Preset)
FitOn = Literal["test", "train"]
FIT_ON: tuple[str, ...] = get_args(FitOn)

# Marks the Settings fields that only matter when an experiment trains networks.
TRAINING = {"training": True}


@dataclasses.dataclass(frozen=True)
class Settings:
    """Everything an experiment run depends on.

    Attributes:
      preset: the preset the rest started from.
      net: network settings.
      train: optimisation settings.
      resolutions: network input resolutions in m/px, one prior each.
      alpha: Dirichlet concentration (>= 0), "fit" for empirical Bayes at every n, or
        "fit-people" for empirical Bayes on effective counts (each person once per cell).
      chunk: observations per curve step.
      max_n: the largest n of the curves (the whole dataset is added as the
        last point when it is smaller).
      fit_on: build the ATC models from the "test" day's first n observations
        (the paper's text) or the "train" day's (the published scripts).
      missing: metric policy for observations without a model.
      fig4_n: n of the BFF and FF panels of Fig. 4.
      grid_resolution: floor-field cell size in metres.
      data_parallel: split each training batch over all devices (batch sizes
        must divide over them).
      min_speed: track rows slower than this (m/s) are people standing, left
        out of every floor field and counted (0 keeps all rows).
      min_cell_count: cells with fewer observations than this are left out
        of training and validation (their floor field is a noisy target).
    """

    preset: Preset
    net: NetConfig
    train: TrainConfig
    resolutions: tuple[float, ...] = dataclasses.field(default=(0.4, 0.8, 1.0), metadata=TRAINING)
    alpha: Alpha = 5.0
    chunk: int = 2000
    max_n: int = 140_000
    fit_on: FitOn = dataclasses.field(default="test", metadata=TRAINING)
    missing: Missing = "uniform"
    fig4_n: int = 10_000
    grid_resolution: float = 1.0
    data_parallel: bool = dataclasses.field(default=False, metadata=TRAINING)
    min_speed: float = DEFAULT_MIN_SPEED
    min_cell_count: int = dataclasses.field(default=1, metadata=TRAINING)

    def __post_init__(self):
        try:
            object.__setattr__(self, "resolutions", tuple(float(r) for r in self.resolutions))
        except (TypeError, ValueError):
            raise ValueError(f"resolutions: expected numbers in m/px, got {self.resolutions!r}") from None
        if self.preset not in PRESETS:
            raise ValueError(f"preset: must be one of {', '.join(PRESETS)}, got {self.preset!r}")
        if not isinstance(self.net, NetConfig) or not isinstance(self.train, TrainConfig):
            raise ValueError("Settings: net must be a NetConfig and train a TrainConfig")
        if not self.resolutions or not all(math.isfinite(r) and r > 0 for r in self.resolutions):
            raise ValueError(f"resolutions: need at least one positive resolution in m/px, got {self.resolutions}")
        if len(set(self.resolutions)) != len(self.resolutions):
            raise ValueError(f"resolutions: each may appear once, got {self.resolutions}")
        a = self.alpha
        if a not in FITTED_ALPHAS and not (
            isinstance(a, (int, float)) and _is_number(a) and math.isfinite(a) and a >= 0
        ):
            raise ValueError(f"alpha: must be a number >= 0, 'fit' or 'fit-people', got {self.alpha!r}")
        if not (_is_number(self.min_speed) and math.isfinite(self.min_speed) and self.min_speed >= 0):
            raise ValueError(f"min_speed: must be a number of m/s >= 0 (0 keeps every row), got {self.min_speed!r}")
        for name in ("chunk", "max_n", "fig4_n", "min_cell_count"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < (0 if name == "max_n" else 1):
                raise ValueError(f"{name}: must be an integer >= {0 if name == 'max_n' else 1}, got {value!r}")
        if self.fit_on not in FIT_ON:
            raise ValueError(f"fit_on: must be one of {', '.join(FIT_ON)}, got {self.fit_on!r}")
        if self.missing not in MISSING_POLICIES:
            raise ValueError(f"missing: must be one of {', '.join(MISSING_POLICIES)}, got {self.missing!r}")
        if not (_is_number(self.grid_resolution) and math.isfinite(self.grid_resolution) and self.grid_resolution > 0):
            raise ValueError(f"grid_resolution: must be a positive number of metres, got {self.grid_resolution!r}")
        if not isinstance(self.data_parallel, bool):
            raise ValueError(f"data_parallel: must be true or false, got {self.data_parallel!r}")

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["net"] = self.net.to_dict()
        d["resolutions"] = list(self.resolutions)
        return d


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def preset(name: str) -> Settings:
    if name == "paper":
        return Settings("paper", NetConfig(), TrainConfig())
    if name == "cpu":
        # About 0.3 s per step at batch 32 on 2 cores: 3 x 30 epochs of the
        # mall's ~1,450 cells in about 25 minutes.
        net = NetConfig(
            window=32, first_filters=16, growth=8, down_layers=(2,) * 4, bottleneck_layers=2, up_layers=(2,) * 4
        )
        return Settings("cpu", net, TrainConfig(epochs=30))
    if name == "quick":
        return Settings("quick", tiny_config(), TrainConfig(epochs=2, eval_batch=64), max_n=20_000, fig4_n=2000)
    raise ValueError(f"unknown preset {name!r}; choose from {', '.join(PRESETS)}")


def default_preset() -> tuple[str, str]:
    """(preset, reason): paper on a GPU or TPU, cpu otherwise."""
    platform = jax.default_backend()
    if platform in ("gpu", "tpu", "cuda", "rocm"):
        return "paper", f"JAX sees a {platform.upper()}: using the paper's settings"
    return (
        "cpu",
        "JAX sees only a CPU: using the cpu preset (compact network, 30 epochs); --preset paper for the paper's",
    )


def add_arguments(
    parser: argparse.ArgumentParser,
    training: bool = True,
    skip: tuple[str, ...] = (),
    data_dir_help: str = "folder in the published BFF layout (default: the embedded simulated scenes)",
    defaults: dict | None = None,
) -> None:
    """The options every experiment shares, and one per setting (network and training ones when `training`).

    `skip` names Settings fields an experiment has no use for; `defaults`
    gives Settings fields this experiment sets whatever the preset (shown in
    the help as this experiment's default).
    """
    parser.add_argument("--preset", choices=PRESETS, help="paper, cpu or quick (default: paper on GPU/TPU, else cpu)")
    parser.add_argument(
        "--quick", action="store_const", const="quick", dest="preset", help="the same as --preset quick"
    )
    parser.add_argument("--data-dir", help=data_dir_help)
    parser.add_argument("--out", help="results folder (default runs/<experiment>/)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    unused = [f.name for f in dataclasses.fields(Settings) if f.metadata.get("training") and not training]
    config.add_arguments(
        parser,
        Settings,
        "experiment settings (the preset's unless given)",
        skip=("preset", *unused, *skip),
        default_note="paper",
        defaults=defaults,
    )
    if training:
        config.add_arguments(parser, NetConfig, "network settings (NetConfig)", prefix="net.", default_note="paper")
        config.add_arguments(
            parser, TrainConfig, "training settings (TrainConfig)", prefix="train.", default_note="paper"
        )


def settings_from_args(args: argparse.Namespace) -> tuple[Settings, str]:
    """The settings the arguments ask for, and a line saying how the preset was chosen.

    Raises ValueError (naming the setting) for values the dataclasses reject.
    """
    if args.preset:
        name, why = args.preset, f"preset {args.preset} (from the command line)"
    else:
        name, why = default_preset()
    s = preset(name)
    net = dataclasses.replace(s.net, **config.overrides(args, NetConfig, "net."))
    train = dataclasses.replace(s.train, **config.overrides(args, TrainConfig, "train."))
    return dataclasses.replace(s, net=net, train=train, **config.overrides(args, Settings)), why


def parse(parser: argparse.ArgumentParser, argv=None) -> tuple[argparse.Namespace, Settings, str]:
    """Parse the command line into (arguments, settings, how the preset was chosen); a bad setting ends it (exit 2)."""
    args = parser.parse_args(argv)
    try:
        settings, why = settings_from_args(args)
    except ValueError as err:
        parser.error(str(err))
    return args, settings, why
