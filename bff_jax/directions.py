"""Motion directions as k bins centred on E, NE, N, ... (counter-clockwise)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from bff_jax._checks import check_k, check_real
from bff_jax.errors import InputError

# Angles this many float ulps (relative) from a bin edge count as on the edge,
# so pi/8 lands in bin 1 whether it was rounded to float32 or not.
_EDGE_ULPS = 8
_WRAP_FIRST = 1e6  # radians past which a float64 angle is wrapped before JAX's float32 sees it


def direction_bins(angles, k: int = 8):
    """Direction bin of each motion angle.

    Bin i is centred at i * 2pi/k and covers [centre - pi/k, centre + pi/k):
    lower edge inclusive, upper exclusive, angles taken mod 2pi. Jittable.

    Args:
      angles: (...) radians, counter-clockwise from the +x (east) axis; any
        finite value (negative or above 2pi) is valid.
      k: number of bins.

    Returns:
      (...) int32 bins in [0, k). Non-finite angles give bin 0; readers drop
      them before binning.
    """
    k = check_k(k)
    if not isinstance(angles, jax.Array):  # a NumPy array, a number or a list, maybe of traced values
        try:
            concrete = np.asarray(angles)
        except jax.errors.TracerArrayConversionError:
            concrete = None
        except (TypeError, ValueError) as err:
            raise InputError(f"angles: must be real numbers, got {type(angles).__name__} ({err})") from None
        if concrete is not None:
            check_real(concrete, "angles")
            if np.issubdtype(concrete.dtype, np.number) and concrete.dtype != bool:  # past float32: wrapped first
                wide = concrete.astype(np.float64)  # integers too: JAX would cut int64 to int32
                floating = np.issubdtype(concrete.dtype, np.floating) and concrete.dtype.itemsize <= 8
                with np.errstate(invalid="ignore"):
                    angles = np.where(np.abs(wide) > _WRAP_FIRST, np.mod(wide, 2 * math.pi), wide)
                angles = angles.astype(concrete.dtype if floating else np.float64)
    angles = jnp.asarray(angles)
    if not jnp.issubdtype(angles.dtype, jnp.floating):
        angles = angles.astype(jnp.result_type(float))
    two_pi = 2 * math.pi
    u = jnp.mod(angles, two_pi) * (k / two_pi) + 0.5
    nearest = jnp.round(u)
    tol = _EDGE_ULPS * jnp.finfo(u.dtype).eps * jnp.maximum(1.0, jnp.abs(u))
    u = jnp.where(jnp.abs(u - nearest) <= tol, nearest, u)
    bins = jnp.mod(jnp.floor(u), k)
    return jnp.where(jnp.isfinite(bins), bins, 0).astype(jnp.int32)


def bin_centres(k: int = 8) -> np.ndarray:
    """(k,) float64 centre angle of each bin in radians."""
    k = check_k(k)
    return np.arange(k) * (2 * math.pi / k)


def bin_vectors(k: int = 8) -> np.ndarray:
    """(k, 2) unit vectors (dx, dy) of the bin centres."""
    c = bin_centres(k)
    return np.stack([np.cos(c), np.sin(c)], axis=-1)
