"""Counts and curves for track files larger than memory: one pass, chunk by chunk."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from typing import Protocol

import numpy as np

from bff_jax._checks import check_k, check_sizes, check_sizes_within
from bff_jax.errors import InputError
from bff_jax.floor_field import cumulative_counts, pad_off_grid, transition_counts
from bff_jax.grid import Grid, check_grid
from bff_jax.likelihood import Alpha, Curves, Missing, curves_from_counts


class Chunk(Protocol):
    """What a stream yields, e.g. the `Tracks` of `bff_jax.io.tracks.iter_curated_csv`."""

    @property
    def x(self) -> np.ndarray: ...

    @property
    def y(self) -> np.ndarray: ...

    @property
    def motion_angle(self) -> np.ndarray: ...

    @property
    def n_dropped(self) -> int: ...

    def __len__(self) -> int: ...


@dataclasses.dataclass(frozen=True)
class StreamedCounts:
    """What one pass over a file gives.

    Attributes:
      cumulative: (T, rows, cols, k) int64 counts of the first n_t observations.
      total: (rows, cols, k) int64 counts of all observations.
      sizes: (T,) the n_t.
      n_observations, n_outside, n_dropped: all rows kept, those off the grid,
        and rows the reader dropped as non-finite.
    """

    cumulative: np.ndarray
    total: np.ndarray
    sizes: np.ndarray
    n_observations: int
    n_outside: int
    n_dropped: int


PAD_TO = 1 << 16  # chunks are padded to a multiple of this many rows


def stream_counts(chunks: Iterable[Chunk], grid: Grid, sizes, k: int = 8) -> StreamedCounts:
    """Counts of a stream of track chunks in file order (e.g. `iter_curated_csv(path, "mm")`).

    Memory is one chunk plus the count tensors, whatever the file's length;
    chunks are padded to a multiple of PAD_TO rows so the counting compiles
    for a few shapes only. Sizes beyond the end of the stream hold the
    counts of everything.
    """
    k = check_k(k)
    sizes = check_sizes(sizes)
    check_grid(grid)
    if isinstance(chunks, (str, bytes)) or not isinstance(chunks, Iterable):
        raise InputError(f"chunks: an iterable of Tracks (iter_curated_csv, ...), got {type(chunks).__name__}")
    cumulative = np.zeros((sizes.size, *grid.shape, k), np.int64)
    total = np.zeros((*grid.shape, k), np.int64)
    offset = outside = dropped = 0
    for chunk in chunks:
        if not all(hasattr(chunk, f) for f in ("x", "y", "motion_angle", "n_dropped")):
            raise InputError(
                f"chunks: each must be a Tracks (x, y, motion_angle, n_dropped), got {type(chunk).__name__}"
            )
        dropped += chunk.n_dropped
        if len(chunk) == 0:
            continue
        xy = pad_off_grid(grid, chunk.x, chunk.y, chunk.motion_angle, PAD_TO)
        counts = np.asarray(transition_counts(grid, *xy, k))
        total += counts
        outside += len(chunk) - int(counts.sum())
        if offset < sizes[-1]:
            cumulative += np.asarray(cumulative_counts(grid, *xy, sizes, k, index_offset=offset))
        offset += len(chunk)
    return StreamedCounts(cumulative, total, sizes, offset, outside, dropped)


def stream_curves(
    chunks: Iterable[Chunk],
    grid: Grid,
    sizes,
    priors: Mapping[str, object] | None = None,
    *,
    alpha: Alpha = 5.0,
    missing: Missing = "uniform",
    k: int = 8,
) -> tuple[Curves, StreamedCounts]:
    """The paper's curves (models from the first n observations, scored on all) in one pass over a stream."""
    if alpha == "fit-people":
        raise InputError('stream_curves: alpha="fit-people" needs person ids; use likelihood_curves(fit_person_id=...)')
    counts = stream_counts(chunks, grid, sizes, k)
    if counts.n_observations == 0:
        raise InputError("stream_curves: the stream holds no observations")
    check_sizes_within(counts.sizes, counts.n_observations, "observations")
    curves = curves_from_counts(
        counts.cumulative,
        counts.total,
        counts.sizes,
        grid,
        counts.n_observations,
        counts.n_observations,
        counts.n_outside,
        priors,
        alpha,
        missing,
    )
    return curves, counts
