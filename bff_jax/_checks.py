"""Argument checks shared by the public functions (concrete values only)."""

from __future__ import annotations

import jax
import numpy as np

from bff_jax.defaults import MAX_ALPHA as MAX_ALPHA
from bff_jax.errors import InputError

PRIOR_SUM_ATOL = 1e-3


MAX_K = 1024  # direction bins at most: a third of a degree each, far finer than any track resolves


def whole(value, least: int | None = None, most: int | None = None) -> bool:
    """True if value is an int or NumPy integer (a bool is not) from least to most, where they are given."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        return False
    return bool((least is None or value >= least) and (most is None or value <= most))


def person_ids(value, name: str = "person_id") -> np.ndarray:
    """(n,) integer person ids as an array, or InputError naming them: text, floats, NaN and bools are no ids."""
    check_real(value, name)
    ids = np.asarray(value)
    if ids.ndim != 1 or ids.dtype == bool or not np.issubdtype(ids.dtype, np.integer):
        raise InputError(f"{name}: a 1-D array of whole-number ids, got {ids.dtype} of shape {ids.shape}")
    return ids


def check_k(k) -> int:
    """k as an int, or ValueError unless it is a whole number of direction bins from 1 to MAX_K."""
    if not whole(k, 1, MAX_K):
        raise InputError(f"k must be a positive integer number of direction bins (at most {MAX_K}), got {_shown(k)}")
    return int(k)


def is_traced(*values) -> bool:
    """True if any value is a JAX tracer (inside jit, vmap or grad)."""
    return any(isinstance(v, jax.core.Tracer) for v in values)


def check_prior(prior, name: str = "prior") -> None:
    """Raise ValueError unless prior (..., k) is non-negative with rows summing to 1."""
    check_real(prior, name)
    p = np.asarray(prior, dtype=np.float64)
    if p.ndim < 1 or p.shape[-1] < 1:
        raise InputError(f"{name}: expected shape (..., k), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InputError(
            f"{name}: {int((~np.isfinite(p)).sum())} entries are NaN or infinite{_first((~np.isfinite(p)).any(-1))}"
        )
    if np.any(p < 0):
        raise InputError(
            f"{name}: {int((p < 0).sum())} entries are negative (min {p.min():.3g}){_first((p < 0).any(-1))}"
        )
    sums = p.sum(axis=-1)
    atol = sum_tolerance(prior)
    bad = np.abs(sums - 1.0) > atol
    if np.any(bad):
        worst = sums.flat[np.argmax(np.abs(sums - 1.0))]
        raise InputError(
            f"{name}: {int(bad.sum())} of {bad.size} rows do not sum to 1 "
            f"(within {atol:.3g}); worst sums to {worst:.6g}{_first(bad)}"
        )


def sum_tolerance(value) -> float:
    """How far from 1 a row of `value` may sum: PRIOR_SUM_ATOL, or a float16 or bfloat16 row's rounding (each
    entry is rounded to its relative eps / 2, so the sum is too: a bfloat16 softmax is within about 0.005)."""
    dtype = getattr(value, "dtype", None)
    if dtype is None or not narrow_float(dtype):
        return PRIOR_SUM_ATOL
    return max(PRIOR_SUM_ATOL, float(jax.numpy.finfo(dtype).eps))


def narrow_float(dtype) -> bool:
    """Whether `dtype` is a float of fewer than 32 bits (float16, bfloat16): computed in float32 here."""
    return bool(jax.numpy.issubdtype(dtype, jax.numpy.floating) and jax.numpy.finfo(dtype).bits < 32)


def widened_prior(prior):
    """A float16 or bfloat16 prior as float32 rows renormalised to sum to 1 (they did only to their rounding);
    any other prior as it is."""
    if not hasattr(prior, "dtype") or not narrow_float(prior.dtype):
        return prior
    wide = jax.numpy.asarray(prior, jax.numpy.float32)
    return wide / wide.sum(-1, keepdims=True)


def _first(bad_cells) -> str:
    """ "; the first at cell (r, c)" for a boolean array over the cell axes (...), "" without cell axes."""
    bad_cells = np.asarray(bad_cells)
    if bad_cells.ndim == 0:
        return ""
    return f"; the first at cell {tuple(int(i) for i in np.argwhere(bad_cells)[0])}"


def check_model(model, name: str = "model") -> None:
    """Raise ValueError unless every row of model (..., k) is all zero ("no model") or a distribution.

    A distribution here: finite, non-negative entries summing to 1 within
    PRIOR_SUM_ATOL. The message names the first bad cell.
    """
    m = np.asarray(model, dtype=np.float64)
    sums = m.sum(axis=-1)
    empty = np.all(m == 0, axis=-1)
    atol = sum_tolerance(model)
    ok = empty | (np.all(np.isfinite(m) & (m >= 0), axis=-1) & (np.abs(sums - 1.0) <= atol))
    if not ok.all():
        cell = tuple(int(i) for i in np.argwhere(~ok)[0])
        raise InputError(
            f"{name}: {int((~ok).sum())} of {ok.size} cells are neither all zero (no model) nor a distribution "
            f"(non-negative, summing to 1 within {atol:.3g}); the first is cell {cell}: "
            f"{m[cell].round(4).tolist()}"
        )


def _check_unmasked(value, name: str) -> None:
    """InputError for a NumPy masked array: JAX refuses them, and NumPy's functions would use masked entries."""
    if isinstance(value, np.ma.MaskedArray):
        masked = int(np.ma.count_masked(value))
        raise InputError(f"{name}: a masked array ({masked:,} masked entries); pass its unmasked entries or .filled()")


def check_real(value, name: str) -> None:
    """InputError unless value holds real numbers JAX can take, in one shape (tracers: not complex)."""
    _check_unmasked(value, name)
    try:
        dtype = value.dtype if hasattr(value, "dtype") else np.asarray(value).dtype
    except (TypeError, ValueError, OverflowError):  # a ragged list, or ints past int64
        raise InputError(f"{name}: must be real numbers of one shape, got {type(value).__name__}") from None
    if np.issubdtype(dtype, np.complexfloating):
        raise InputError(f"{name}: complex numbers are not allowed; pass real ones")
    if is_traced(value):
        return
    floating = np.issubdtype(dtype, np.floating) or dtype == jax.numpy.bfloat16  # no NumPy float type
    if dtype.kind in "mM" or not (np.issubdtype(dtype, np.integer) or floating):
        raise InputError(f"{name}: must be real numbers, got {dtype}")
    if dtype.itemsize > 8:
        raise InputError(f"{name}: {dtype} is wider than the float64 JAX computes with; pass float64")


def check_counts(counts, name: str = "counts") -> None:
    check_real(counts, name)
    c = np.asarray(counts)
    if c.ndim < 1:
        raise InputError(f"{name}: expected shape (..., k), got a scalar")
    if not np.all(np.isfinite(c)):
        raise InputError(f"{name}: contains NaN or infinite entries")
    if np.any(c < 0):
        raise InputError(f"{name}: {int((c < 0).sum())} entries are negative")
    if np.issubdtype(c.dtype, np.integer) and c.size and c.max() > np.iinfo(np.int32).max:
        raise InputError(f"{name}: {c.max():,} is beyond the int32 counts JAX computes with (2,147,483,647)")
    if np.issubdtype(c.dtype, np.floating) and c.size and float(c.max()) > MAX_ALPHA:
        raise InputError(f"{name}: {c.max():.3g} is too large (counts and alpha at most {MAX_ALPHA:g})")


def check_prior_fits(prior, counts) -> None:
    """ValueError unless prior (..., k) broadcasts to the shape of counts (..., k)."""
    p, c = np.shape(prior), np.shape(counts)
    try:
        fits = np.broadcast_shapes(p, c) == c
    except ValueError:
        fits = False
    if not fits:
        raise InputError(f"prior of shape {p} does not fit counts of shape {c} (one (k,) prior or one per cell)")


def check_alpha_type(alpha, name: str = "alpha") -> None:
    """ValueError unless alpha is a number or an array (a str, list or tuple is not: jit takes arrays)."""
    if isinstance(alpha, (bool, np.bool_)) or (isinstance(alpha, np.ndarray) and alpha.dtype == bool):
        raise InputError(f"{name}: must be a number >= 0 or an array of them, not a bool, got {alpha!r}")
    if alpha is None or isinstance(alpha, (str, bytes, list, tuple, dict, set)):
        raise InputError(
            f"{name}: must be a number >= 0 or an array of them (not a {type(alpha).__name__}), got {alpha!r}"
        )


def check_alpha(alpha, name: str = "alpha") -> None:
    check_alpha_type(alpha, name)
    check_real(alpha, name)
    try:
        a = np.asarray(alpha, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name}: must be a number >= 0 or an array of them, got {alpha!r}") from None
    if not np.all(np.isfinite(a)):
        bad = int((~np.isfinite(a)).sum())
        raise InputError(f"{name}: must be finite, got {_shown(alpha) if a.ndim == 0 else f'{bad} NaN or infinite'}")
    if np.any(a > float(np.float32(MAX_ALPHA))):  # MAX_ALPHA as float32 stores it, which is a little above
        raise InputError(f"{name}: {a.max():.3g} is too large (at most {MAX_ALPHA:g}; float32 would overflow)")
    if np.any(a < 0):
        raise InputError(f"{name}: must be >= 0, got min {a.min():.6g}")


def check_points(x, y, angles) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Shapes equal and values finite; returns the inputs unchanged."""
    if not is_traced(x, y, angles):
        for name, v in (("x", x), ("y", y), ("angles", angles)):
            check_real(v, name)
    shapes = {np.shape(x), np.shape(y), np.shape(angles)}
    if len(shapes) != 1:
        raise InputError(
            f"x, y and angles must have the same shape, got {np.shape(x)}, {np.shape(y)}, {np.shape(angles)}"
        )
    if not is_traced(x, y, angles):
        for name, v in (("x", x), ("y", y), ("angles", angles)):
            finite = np.isfinite(np.asarray(v))
            if not finite.all():
                raise InputError(
                    f"{name}: {int(finite.size - finite.sum())} values are NaN or infinite "
                    "(the track readers drop such rows and count them)"
                )
    return x, y, angles


def check_sizes(sizes, name: str = "sizes") -> np.ndarray:
    """Sample sizes n_t of a curve: a non-empty, non-decreasing 1-D integer array >= 0, returned as int64."""
    s = np.asarray(sizes)
    if s.ndim != 1 or s.size == 0 or not np.issubdtype(s.dtype, np.integer):
        raise InputError(
            f"{name}: expected a non-empty 1-D integer array of observation counts, got shape {s.shape} {s.dtype}"
        )
    if np.any(s < 0) or np.any(np.diff(s) < 0):
        raise InputError(f"{name}: must be non-negative and non-decreasing")
    if s.dtype == np.uint64:  # sizes past int64 are past any data: every observation, as 2**62 is
        s = np.minimum(s, np.uint64(np.iinfo(np.int64).max))
    return s.astype(np.int64)


def check_sizes_within(sizes, n: int, what: str = "fit observations") -> None:
    """Sample sizes may not ask for more observations than there are."""
    sizes = check_sizes(sizes)
    if sizes.size and sizes.max() > n:
        raise InputError(f"sizes: largest {sizes.max()} exceeds the {n} {what}")


def _shown(value) -> str:
    """A value's repr, at most 60 characters (a 400-digit number is not echoed whole)."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def scalar(value, name: str, ok=lambda v: True, requirement: str = "a finite number", finite: bool = True) -> float:
    """A real number (int, float, NumPy or 0-d JAX scalar; not a bool) as a finite float for which `ok` holds, else
    InputError "name: requirement, got value". With `finite` False, infinities and NaN are numbers too."""
    concrete = isinstance(value, (jax.Array, np.ndarray)) and value.ndim == 0 and not is_traced(value)
    if concrete and (np.issubdtype(value.dtype, np.integer) or np.issubdtype(value.dtype, np.floating)):
        value = value.item()
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        kind = " (a traced value: pass it as a static argument)" if is_traced(value) else ""
        raise InputError(f"{name}: {requirement}, got {_shown(value)}{kind}")
    try:
        v = float(value)
    except OverflowError:
        raise InputError(f"{name}: {requirement}, got {_shown(value)} (beyond float64)") from None
    if not ((np.isfinite(v) or not finite) and ok(v)):
        raise InputError(f"{name}: {requirement}, got {_shown(value)}")
    return v


def real_array(value, name: str, shape: tuple | None = None, limit: float = np.inf, finite: bool = True) -> np.ndarray:
    """A finite real float64 array (of `shape` where given, each |entry| < `limit`), else InputError naming it:
    complex numbers, strings, bools, ragged lists, NaN and infinities (unless not `finite`: NaN marking no value) are
    refused."""
    _check_unmasked(value, name)
    if value is None or not hasattr(value, "dtype"):
        try:
            value = np.asarray(value)
        except (TypeError, ValueError, OverflowError):
            raise InputError(f"{name}: must be real numbers of one shape, got {type(value).__name__}") from None
    if np.iscomplexobj(value):
        raise InputError(f"{name}: complex numbers are not allowed; pass real ones")
    if value.dtype.kind in "USb" or (value.dtype.kind == "O" and any(v is None for v in value.flat)):
        got = {"U": "text", "S": "text", "b": "bools"}.get(value.dtype.kind, "None")
        raise InputError(f"{name}: must be real numbers, got {got}")
    try:
        a = np.asarray(value, np.float64)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{name}: must be real numbers, got {type(value).__name__}") from None
    if shape is not None and a.shape != shape:
        raise InputError(f"{name}: must be finite with shape {shape}, got {a.shape}")
    if finite and not np.isfinite(a).all():
        raise InputError(f"{name}: must be finite numbers, got {int((~np.isfinite(a)).sum())} NaN or infinite")
    if limit < np.inf and a.size and np.abs(a).max() >= limit:
        raise InputError(f"{name}: entries must be below {limit:.0e} in magnitude, got {np.abs(a).max():.3g}")
    return a
