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
      inputs: the map layers of each scale's window (`bff_jax.prior.windows.map_layers`): "occupancy"
        first (the paper's only input), then any of "unknown" (unknown map space, e.g. a camera view's
        outside, as possible entrances) and "walls" (distance to the nearest wall, capped at 4 m).
      concentration_head: also predict each cell's Dirichlet concentration (a learned alpha map): one
        more output channel, exp'd (see `split_output`); trained only by the Dirichlet-multinomial loss.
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
    inputs: tuple[str, ...] = ("occupancy",)
    concentration_head: bool = False
    conv: ConvKernel = "auto"

    def __post_init__(self):
        for name in ("window", "first_filters", "growth", "bottleneck_layers", "k"):
            if not _is_int(getattr(self, name)):
                raise ConfigError(f"NetConfig: {name} must be an integer, got {getattr(self, name)!r}")
        for name in ("down_layers", "up_layers", "scales", "inputs"):  # a generator is read once
            value = getattr(self, name)
            if not isinstance(value, (list, tuple)):
                raise ConfigError(f"NetConfig: {name} must be a list or tuple, got {value!r:.60}")
            object.__setattr__(self, name, tuple(value))
        for name in ("down_layers", "up_layers"):
            layers = getattr(self, name)
            if not all(_is_int(v) for v in layers):
                raise ConfigError(f"NetConfig: {name} must be integers (layers per block), got {layers!r}")
            object.__setattr__(self, name, tuple(int(v) for v in layers))
        if not self.scales or not all(_is_int(v) for v in self.scales):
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
        dropout = self.dropout
        if isinstance(dropout, bool) or not isinstance(dropout, (int, float, np.integer, np.floating)):
            raise ConfigError(f"NetConfig: dropout must be a number in [0, 1), got {dropout!r:.40}")
        if not 0 <= dropout < 1:
            raise ConfigError(f"NetConfig: dropout must be in [0, 1), got {dropout}")
        if self.upsampling not in UPSAMPLING:
            raise ConfigError(f"NetConfig: upsampling must be one of {UPSAMPLING}, got {self.upsampling!r}")
        if isinstance(self.inputs, (str, bytes)) or not all(isinstance(v, str) for v in self.inputs):
            raise ConfigError(f"NetConfig: inputs must be names of map layers, got {self.inputs!r}")
        object.__setattr__(self, "inputs", tuple(self.inputs))
        extra = ("unknown", "walls")
        if (
            self.inputs[:1] != ("occupancy",)
            or len(set(self.inputs)) != len(self.inputs)
            or any(v not in extra for v in self.inputs[1:])
        ):
            raise ConfigError(f"NetConfig: inputs must be 'occupancy' then distinct ones of {extra}, got {self.inputs}")
        if not isinstance(self.concentration_head, (bool, np.bool_)):
            raise ConfigError(f"NetConfig: concentration_head must be true or false, got {self.concentration_head!r}")
        if self.conv not in CONV_KERNELS:
            raise ConfigError(f"NetConfig: conv must be one of {CONV_KERNELS}, got {self.conv!r}")

    @property
    def channels(self) -> int:
        """Input channels: per scale, one window per map layer."""
        return len(self.scales) * len(self.inputs)

    @property
    def outputs(self) -> int:
        """Output channels: k probabilities, and the concentration with `concentration_head`."""
        return self.k + int(self.concentration_head)

    @property
    def centre(self) -> int:
        """Row and column of the output pixel that is the window centre's prior."""
        return self.window // 2

    def architecture(self) -> dict:
        """`to_dict()` without the speed setting `conv`: what a checkpoint's arrays depend on. The fields
        added after networks were shipped (`inputs`, `concentration_head`) appear only where not at their
        defaults, so that those networks' checkpoint digests (`checkpoints.network_digest`) still hold."""
        later = {"inputs": ["occupancy"], "concentration_head": False}
        return {k: v for k, v in self.to_dict().items() if k != "conv" and (k not in later or later[k] != v)}

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["down_layers"] = list(self.down_layers)
        d["up_layers"] = list(self.up_layers)
        d["scales"] = list(self.scales)
        d["inputs"] = list(self.inputs)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> NetConfig:
        if not isinstance(d, dict):
            raise ConfigError(f"NetConfig.from_dict: a dict of its fields, got {type(d).__name__}")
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
    """Occupancy windows (B, window, window, channels) -> per-pixel direction probabilities (B, window, window, k),
    and with `concentration_head` each pixel's concentration as a last channel: (B, window, window, k + 1).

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
        x = same_conv(cfg.outputs, (1, 1), conv)(x)
        probs = nn.softmax(x[..., : cfg.k], axis=-1)
        if cfg.concentration_head:
            log_alpha = jnp.clip(x[..., cfg.k :], -LOG_ALPHA_RANGE, LOG_ALPHA_RANGE)
            probs = jnp.concatenate([probs, CONCENTRATION_SCALE * jnp.exp(log_alpha)], axis=-1)
        return probs[:, 0, 0, :] if centre_only else probs


CONCENTRATION_SCALE = 5.0  # the concentration head's output at a raw 0: the fixed alpha of the DM loss's default
LOG_ALPHA_RANGE = 8.0  # its raw output is clipped to +-this: concentrations from 5 e^-8 to 5 e^8


def split_output(output, config: NetConfig):
    """A network output (..., outputs) as (probabilities (..., k), concentration (...) or None)."""
    if not config.concentration_head:
        return output, None
    return output[..., : config.k], output[..., config.k]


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


def widen(variables, narrow: NetConfig, wide: NetConfig):
    """`narrow`'s variables as a `wide` network's that computes the same priors: a warm start for a network
    with more map layers (`inputs`) or a concentration head.

    The new input channels get zero weights in the first convolution, so that they start ignored, and
    the concentration head zero weights and bias (concentration CONCENTRATION_SCALE everywhere). The two
    must agree in every other field (ConfigError naming those that differ).
    """
    free = ("inputs", "concentration_head", "conv")
    differ = [k for k, v in wide.to_dict().items() if k not in free and narrow.to_dict()[k] != v]
    lost = [name for name in narrow.inputs if name not in wide.inputs]
    lost += ["a concentration head"] if narrow.concentration_head and not wide.concentration_head else []
    if differ or lost:
        why = [f"differing: {', '.join(differ)}"] * bool(differ) + [f"the wider lacks {', '.join(lost)}"] * bool(lost)
        raise ConfigError(f"widen: {_described(narrow)} does not extend to {_described(wide)} ({'; '.join(why)})")
    layers, old_layers = len(wide.inputs), len(narrow.inputs)
    # Channel c of the narrow input is layer c % old_layers of scale c // old_layers.
    channels = np.array(
        [(c // old_layers) * layers + wide.inputs.index(narrow.inputs[c % old_layers]) for c in range(narrow.channels)]
    )

    def embed(old, target):
        old = np.asarray(old)
        if old.shape == target.shape:
            return jnp.array(old, copy=True)
        new = np.zeros(target.shape, old.dtype)
        if old.ndim == 4 and old.shape[:2] + old.shape[3:] == target.shape[:2] + target.shape[3:]:
            new[:, :, channels, :] = old  # the first convolution: (3, 3, channels, filters)
        else:
            new[tuple(slice(0, n) for n in old.shape)] = old  # the output convolution: k -> k + 1
        return jnp.asarray(new)

    return jax.tree.map(embed, variables, abstract_variables(wide))


def _described(config: NetConfig) -> str:
    head = " with a concentration head" if config.concentration_head else ""
    return f"a network of inputs {', '.join(config.inputs)}{head}"


def tiny_config(**overrides) -> NetConfig:
    """A 2-level, 1-layer, 8-filter network on 16-pixel windows, for tests."""
    base: dict[str, Any] = dict(
        window=16, first_filters=8, growth=4, down_layers=(1, 1), bottleneck_layers=1, up_layers=(1, 1)
    )
    return NetConfig(**(base | overrides))
