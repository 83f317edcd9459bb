"""FC-DenseNet ("Tiramisu", Jegou et al. 2017) mapping occupancy windows to direction priors."""

from __future__ import annotations

import dataclasses
import flax.linen as nn
import jax
import jax.numpy as jnp

UPSAMPLING = ("nearest", "transposed")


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
    """

    window: int = 64
    first_filters: int = 48
    growth: int = 12
    down_layers: tuple[int, ...] = (4, 4, 4, 4, 4)
    bottleneck_layers: int = 4
    up_layers: tuple[int, ...] = (4, 4, 4, 4, 4)
    dropout: float = 0.2
    k: int = 8
    upsampling: str = "nearest"

    def __post_init__(self):
        object.__setattr__(self, "down_layers", tuple(int(v) for v in self.down_layers))
        object.__setattr__(self, "up_layers", tuple(int(v) for v in self.up_layers))
        if len(self.down_layers) != len(self.up_layers) or not self.down_layers:
            raise ValueError(f"NetConfig: down_layers {self.down_layers} and up_layers {self.up_layers} need the same non-zero length")
        if self.window % (2 ** len(self.down_layers)) or self.window < 2 ** len(self.down_layers):
            raise ValueError(f"NetConfig: window {self.window} must be a multiple of 2 ** levels = {2 ** len(self.down_layers)}")
        if min(self.first_filters, self.growth, self.k, self.bottleneck_layers, *self.down_layers, *self.up_layers) < 1:
            raise ValueError("NetConfig: filters, growth, k and layer counts must be positive")
        if not 0 <= self.dropout < 1:
            raise ValueError(f"NetConfig: dropout must be in [0, 1), got {self.dropout}")
        if self.upsampling not in UPSAMPLING:
            raise ValueError(f"NetConfig: upsampling must be one of {UPSAMPLING}, got {self.upsampling!r}")

    @property
    def centre(self) -> int:
        """Row and column of the output pixel that is the window centre's prior."""
        return self.window // 2

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["down_layers"] = list(self.down_layers)
        d["up_layers"] = list(self.up_layers)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> NetConfig:
        unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"NetConfig: unknown fields {sorted(unknown)}")
        return cls(**d)


class DenseLayer(nn.Module):
    """BatchNorm -> ReLU -> 3x3 convolution (growth filters) -> channel dropout."""

    growth: int
    dropout: float

    @nn.compact
    def __call__(self, x, *, train: bool):
        x = nn.BatchNorm(use_running_average=not train, momentum=0.9, epsilon=1e-5)(x)
        x = nn.relu(x)
        x = nn.Conv(self.growth, (3, 3), padding="SAME")(x)
        return nn.Dropout(self.dropout, broadcast_dims=(1, 2), deterministic=not train)(x)


class DenseBlock(nn.Module):
    """Each layer sees the block input and all earlier layers' outputs.

    Returns (input and all new features, new features only), concatenated on channels.
    """

    layers: int
    growth: int
    dropout: float

    @nn.compact
    def __call__(self, x, *, train: bool):
        new = []
        for _ in range(self.layers):
            out = DenseLayer(self.growth, self.dropout)(x, train=train)
            new.append(out)
            x = jnp.concatenate([x, out], axis=-1)
        return x, jnp.concatenate(new, axis=-1)


class TransitionDown(nn.Module):
    """BatchNorm -> ReLU -> 1x1 convolution (same channels) -> dropout -> 2x2 max-pool."""

    dropout: float

    @nn.compact
    def __call__(self, x, *, train: bool):
        x = nn.BatchNorm(use_running_average=not train, momentum=0.9, epsilon=1e-5)(x)
        x = nn.relu(x)
        x = nn.Conv(x.shape[-1], (1, 1))(x)
        x = nn.Dropout(self.dropout, broadcast_dims=(1, 2), deterministic=not train)(x)
        return nn.max_pool(x, (2, 2), strides=(2, 2))


class TransitionUp(nn.Module):
    """Doubles the resolution, keeping the channel count."""

    upsampling: str

    @nn.compact
    def __call__(self, x):
        channels = x.shape[-1]
        if self.upsampling == "transposed":
            return nn.ConvTranspose(channels, (3, 3), strides=(2, 2), padding="SAME")(x)
        x = jnp.repeat(jnp.repeat(x, 2, axis=1), 2, axis=2)
        return nn.relu(nn.Conv(channels, (3, 3), padding="SAME")(x))


class FCDenseNet(nn.Module):
    """Occupancy windows (B, window, window, 1) -> per-pixel direction probabilities (B, window, window, k)."""

    config: NetConfig = NetConfig()

    @nn.compact
    def __call__(self, x, *, train: bool):
        cfg = self.config
        if x.ndim != 4 or x.shape[1:] != (cfg.window, cfg.window, 1):
            raise ValueError(f"FCDenseNet: expected input (B, {cfg.window}, {cfg.window}, 1), got {x.shape}")
        x = nn.Conv(cfg.first_filters, (3, 3), padding="SAME")(x)
        skips = []
        for layers in cfg.down_layers:
            x, _ = DenseBlock(layers, cfg.growth, cfg.dropout)(x, train=train)
            skips.append(x)
            x = TransitionDown(cfg.dropout)(x, train=train)
        _, new = DenseBlock(cfg.bottleneck_layers, cfg.growth, cfg.dropout)(x, train=train)
        for layers, skip in zip(cfg.up_layers, reversed(skips)):
            x = jnp.concatenate([TransitionUp(cfg.upsampling)(new), skip], axis=-1)
            x, new = DenseBlock(layers, cfg.growth, cfg.dropout)(x, train=train)
        # Each up block passes on its new features; the last one's output is all of x.
        x = nn.Conv(cfg.k, (1, 1))(x)
        return nn.softmax(x, axis=-1)


def init_variables(config: NetConfig, key, batch: int = 1):
    """{'params': ..., 'batch_stats': ...} for a network of this configuration."""
    model = FCDenseNet(config)
    x = jnp.zeros((batch, config.window, config.window, 1), jnp.float32)
    return model.init({"params": key}, x, train=False)


def abstract_variables(config: NetConfig):
    """Shapes and dtypes of the variables, without computing them."""
    return jax.eval_shape(lambda key: init_variables(config, key), jax.random.key(0))


def parameter_count(config: NetConfig) -> int:
    params = abstract_variables(config)["params"]
    return sum(int(jnp.size(p)) for p in jax.tree_util.tree_leaves(params))


def centre_output(probabilities, config: NetConfig):
    """(B, window, window, k) -> (B, k), the prior of each window's centre cell."""
    c = config.centre
    return probabilities[:, c, c, :]


def tiny_config(**overrides) -> NetConfig:
    """A 2-level, 1-layer, 8-filter network on 16-pixel windows, for tests."""
    base = dict(window=16, first_filters=8, growth=4, down_layers=(1, 1), bottleneck_layers=1, up_layers=(1, 1))
    return NetConfig(**(base | overrides))
