"""FC-DenseNet ("Tiramisu", Jegou et al. 2017) mapping occupancy windows to direction priors."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Literal, get_args

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from bff_jax.errors import ConfigError, InputError
from bff_jax.prior.conv import CONV_KERNELS, ConvKernel, conv_general_dilated_for

Upsampling = Literal["nearest", "transposed"]
UPSAMPLING: tuple[str, ...] = get_args(Upsampling)


@dataclasses.dataclass(frozen=True)
class NetConfig:
    """Every number of the network; the defaults are the paper's published model.

    Attributes:
      window: input side in pixels, divisible by 2 ** len(down_layers).
      first_filters: filters of the first 3x3 convolution.
      growth: filters each dense layer adds.
      down_layers: dense layers per down block (one block per level).
      bottleneck_layers: dense layers of the bottleneck block.
      up_layers: dense layers per up block, from the coarsest level up.
      dropout: channel dropout rate after each dense layer and transition down.
      k: direction bins (output channels).
      upsampling: "nearest" (2x nearest neighbour then 3x3 convolution, the
        published code's default) or "transposed" (3x3 transposed convolution,
        stride 2, as the paper's text says).
      scales: input channels as multiples of the input resolution: (1,) is
        one window; (1, 2, 4) stacks windows of the same cell at r, 2r and 4r
        m/px (e.g. 0.4, 0.8 and 1.6) as three channels of one network.
      conv: which convolution kernels run (`bff_jax.prior.conv.ConvKernel`):
        "auto" (the wide-product "narrow" kernels on CPU, XLA's own on GPU and
        TPU), "narrow", "cpu" or "xla". A speed setting: every choice gives
        the same numbers, and checkpoints load and resume under any of them.
    """

    window: int = 64
    first_filters: int = 48
    growth: int = 12
    down_layers: tuple[int, ...] = (4, 4, 4, 4, 4)
    bottleneck_layers: int = 4
    up_layers: tuple[int, ...] = (4, 4, 4, 4, 4)
    dropout: float = 0.2
    k: int = 8
    upsampling: Upsampling = "nearest"
    scales: tuple[int, ...] = (1,)
    conv: ConvKernel = "auto"

    def __post_init__(self):
        for name in ("window", "first_filters", "growth", "bottleneck_layers", "k"):
            if not _is_int(getattr(self, name)):
                raise ConfigError(f"NetConfig: {name} must be an integer, got {getattr(self, name)!r}")
        for name in ("down_layers", "up_layers"):
            layers = getattr(self, name)
            if isinstance(layers, (str, bytes)) or not all(_is_int(v) for v in layers):
                raise ConfigError(f"NetConfig: {name} must be integers (layers per block), got {layers!r}")
            object.__setattr__(self, name, tuple(int(v) for v in layers))
        if isinstance(self.scales, (str, bytes)) or not self.scales or not all(_is_int(v) for v in self.scales):
            raise ConfigError(
                f"NetConfig: scales must be positive integers (multiples of the resolution), got {self.scales!r}"
            )
        object.__setattr__(self, "scales", tuple(int(v) for v in self.scales))
        if min(self.scales) < 1 or len(set(self.scales)) != len(self.scales):
            raise ConfigError(f"NetConfig: scales must be distinct positive integers, got {self.scales}")
        if len(self.down_layers) != len(self.up_layers) or not self.down_layers:
            raise ConfigError(
                f"NetConfig: down_layers {self.down_layers} and up_layers {self.up_layers} "
                "need the same non-zero length"
            )
        if self.window % (2 ** len(self.down_layers)) or self.window < 2 ** len(self.down_layers):
            raise ConfigError(
                f"NetConfig: window {self.window} must be a multiple of 2 ** levels = {2 ** len(self.down_layers)}"
            )
        if min(self.first_filters, self.growth, self.k, self.bottleneck_layers, *self.down_layers, *self.up_layers) < 1:
            raise ConfigError("NetConfig: filters, growth, k and layer counts must be positive")
        if not 0 <= self.dropout < 1:
            raise ConfigError(f"NetConfig: dropout must be in [0, 1), got {self.dropout}")
        if self.upsampling not in UPSAMPLING:
            raise ConfigError(f"NetConfig: upsampling must be one of {UPSAMPLING}, got {self.upsampling!r}")
        if self.conv not in CONV_KERNELS:
            raise ConfigError(f"NetConfig: conv must be one of {CONV_KERNELS}, got {self.conv!r}")

    @property
    def channels(self) -> int:
        """Input channels: one window per scale."""
        return len(self.scales)

    @property
    def centre(self) -> int:
        """Row and column of the output pixel that is the window centre's prior."""
        return self.window // 2

    def architecture(self) -> dict:
        """`to_dict()` without the speed setting `conv`: what a checkpoint's arrays depend on."""
        return {k: v for k, v in self.to_dict().items() if k != "conv"}

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["down_layers"] = list(self.down_layers)
        d["up_layers"] = list(self.up_layers)
        d["scales"] = list(self.scales)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> NetConfig:
        unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ConfigError(f"NetConfig: unknown fields {sorted(unknown)}")
        return cls(**d)


def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def same_conv(features: int, kernel: tuple[int, int], conv: ConvKernel) -> nn.Conv:
    """A SAME, stride-1 convolution run by `conv`'s kernels (see `bff_jax.prior.conv`)."""
    return nn.Conv(features, kernel, padding="SAME", conv_general_dilated=conv_general_dilated_for(conv))


def _norm_relu_conv_dropout(x, features: int, kernel: tuple[int, int], dropout: float, train: bool, conv: ConvKernel):
    """BatchNorm -> ReLU -> convolution -> channel dropout, as submodules of the calling module."""
    x = nn.BatchNorm(use_running_average=not train, momentum=0.9, epsilon=1e-5)(x)
    x = same_conv(features, kernel, conv)(nn.relu(x))
    return nn.Dropout(dropout, broadcast_dims=(1, 2), deterministic=not train)(x)


class DenseLayer(nn.Module):
    """BatchNorm -> ReLU -> 3x3 convolution (growth filters) -> channel dropout."""

    growth: int
    dropout: float
    conv: ConvKernel = "auto"

    @nn.compact
    def __call__(self, x, *, train: bool):
        return _norm_relu_conv_dropout(x, self.growth, (3, 3), self.dropout, train, self.conv)


class DenseBlock(nn.Module):
    """Each layer sees the block input and all earlier layers' outputs.

    Returns (input and all new features, new features only), concatenated on channels.
    """

    layers: int
    growth: int
    dropout: float
    conv: ConvKernel = "auto"

    @nn.compact
    def __call__(self, x, *, train: bool):
        new = []
        for _ in range(self.layers):
            out = DenseLayer(self.growth, self.dropout, self.conv)(x, train=train)
            new.append(out)
            x = jnp.concatenate([x, out], axis=-1)
        return x, jnp.concatenate(new, axis=-1)


class TransitionDown(nn.Module):
    """BatchNorm -> ReLU -> 1x1 convolution (same channels) -> dropout -> 2x2 max-pool."""

    dropout: float
    conv: ConvKernel = "auto"

    @nn.compact
    def __call__(self, x, *, train: bool):
        x = _norm_relu_conv_dropout(x, x.shape[-1], (1, 1), self.dropout, train, self.conv)
        return max_pool_2x2(x)


def max_pool_2x2(x):
    """2x2 max-pool, stride 2, of (B, H, W, C) with even H and W.

    The same values as `nn.max_pool(x, (2, 2), strides=(2, 2))`, written as a
    reshape and a max: on CPU its gradient is an elementwise mask, where the
    reduce-window form builds index tensors and a scatter (measured here:
    about 0.5 s of a 4.5 s train step). At ties the gradient is shared
    equally rather than given to one element.
    """
    b, h, w, c = x.shape
    return x.reshape(b, h // 2, 2, w // 2, 2, c).max(axis=(2, 4))


class TransitionUp(nn.Module):
    """Doubles the resolution, keeping the channel count."""

    upsampling: Upsampling
    conv: ConvKernel = "auto"

    @nn.compact
    def __call__(self, x):
        channels = x.shape[-1]
        if self.upsampling == "transposed":
            return nn.ConvTranspose(channels, (3, 3), strides=(2, 2), padding="SAME")(x)
        x = jnp.repeat(jnp.repeat(x, 2, axis=1), 2, axis=2)
        return nn.relu(same_conv(channels, (3, 3), self.conv)(x))


class FCDenseNet(nn.Module):
    """Occupancy windows (B, window, window, channels) -> per-pixel direction probabilities (B, window, window, k).

    With centre_only=True the up path computes only the region that feeds the
    centre pixel (see `up_path_crops`) and the result is (B, k), the centre's
    probabilities. In inference mode these equal the full output's centre to
    float rounding; in training mode batch statistics come from the cropped
    regions, so the two differ. Parameters are the same in both modes.
    """

    config: NetConfig = NetConfig()

    @nn.compact
    def __call__(self, x, *, train: bool, centre_only: bool = False):
        cfg = self.config
        if x.ndim != 4 or x.shape[1:] != (cfg.window, cfg.window, cfg.channels):
            raise InputError(
                f"FCDenseNet: expected input (B, {cfg.window}, {cfg.window}, {cfg.channels}), got {x.shape}"
            )
        conv = cfg.conv
        x = same_conv(cfg.first_filters, (3, 3), conv)(x)
        skips = []
        for layers in cfg.down_layers:
            x, _ = DenseBlock(layers, cfg.growth, cfg.dropout, conv)(x, train=train)
            skips.append(x)
            x = TransitionDown(cfg.dropout, conv)(x, train=train)
        _, new = DenseBlock(cfg.bottleneck_layers, cfg.growth, cfg.dropout, conv)(x, train=train)
        crops = up_path_crops(cfg) if centre_only else [None] * len(skips)
        offset = 0  # first row (and column) of `new` within its level
        for layers, skip, crop in zip(cfg.up_layers, reversed(skips), crops):
            if crop is None:
                x = jnp.concatenate([TransitionUp(cfg.upsampling, conv)(new), skip], axis=-1)
            else:
                (src_lo, src_hi), (lo, hi) = crop
                up = TransitionUp(cfg.upsampling, conv)(_square(new, src_lo - offset, src_hi - offset))
                x = jnp.concatenate([_square(up, lo - 2 * src_lo, hi - 2 * src_lo), _square(skip, lo, hi)], axis=-1)
                offset = lo
            x, new = DenseBlock(layers, cfg.growth, cfg.dropout, conv)(x, train=train)
        # Each up block passes on its new features; the last one's output is all of x.
        if centre_only:
            c = cfg.centre - offset
            x = x[:, c : c + 1, c : c + 1, :]
        x = nn.softmax(same_conv(cfg.k, (1, 1), conv)(x), axis=-1)
        return x[:, 0, 0, :] if centre_only else x


def _square(x, lo: int, hi: int):
    """Rows and columns lo..hi (inclusive) of a (B, H, W, C) tensor."""
    return x[:, lo : hi + 1, lo : hi + 1, :]


def up_path_crops(config: NetConfig) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """Per up block, from the coarsest: ((lo, hi) of the features it upsamples, (lo, hi) of its input).

    Ranges are inclusive rows (the same for columns) at the block's own level
    and the level below. Walking back from the centre pixel at full
    resolution: a block of L 3x3 layers needs its input L pixels further out;
    a transition up (3x3 on a 2x nearest upsampling, or a 3x3 stride-2
    transposed convolution) needs the coarser features covering 2 more
    pixels. Outside these ranges the cropped up path's SAME padding differs
    from the full network's, but that never reaches the pixels kept.
    """
    need = (config.centre, config.centre)
    crops = []
    for level, layers in enumerate(reversed(config.up_layers)):
        size = config.window >> level
        block_in = (max(need[0] - layers, 0), min(need[1] + layers, size - 1))
        coarse = size // 2
        need = (max((block_in[0] - 2) // 2, 0), min((block_in[1] + 2) // 2, coarse - 1))
        crops.append((need, block_in))
    return crops[::-1]


def init_variables(config: NetConfig, key, batch: int = 1):
    """{'params': ..., 'batch_stats': ...} for a network of this configuration."""
    model = FCDenseNet(config)
    x = jnp.zeros((batch, config.window, config.window, config.channels), jnp.float32)
    return model.init({"params": key}, x, train=False)


def abstract_variables(config: NetConfig):
    """Shapes and dtypes of the variables, without computing them."""
    return jax.eval_shape(lambda key: init_variables(config, key), jax.random.key(0))


def parameter_count(config: NetConfig) -> int:
    params = abstract_variables(config)["params"]
    return sum(math.prod(p.shape) for p in jax.tree_util.tree_leaves(params))


def centre_output(probabilities, config: NetConfig):
    """(B, window, window, k) -> (B, k), the prior of each window's centre cell (full-output mode)."""
    c = config.centre
    return probabilities[:, c, c, :]


def tiny_config(**overrides) -> NetConfig:
    """A 2-level, 1-layer, 8-filter network on 16-pixel windows, for tests."""
    base: dict[str, Any] = dict(
        window=16, first_filters=8, growth=4, down_layers=(1, 1), bottleneck_layers=1, up_layers=(1, 1)
    )
    return NetConfig(**(base | overrides))
