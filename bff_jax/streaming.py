"""Counts and curves for track files larger than memory: one pass, chunk by chunk."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping

import numpy as np

from bff_jax._checks import check_checkpoints_within
from bff_jax.directions import _check_k
from bff_jax.floor_field import cumulative_counts, pad_off_grid, transition_counts
from bff_jax.grid import Grid
from bff_jax.likelihood import Curves, curves_from_counts
from bff_jax.tracks import Tracks


@dataclasses.dataclass(frozen=True)
class StreamedCounts:
    """What one pass over a file gives.

    Attributes:
      cumulative: (T, rows, cols, k) int64 counts of the first n_t observations.
      total: (rows, cols, k) int64 counts of all observations.
      checkpoints: (T,) the n_t.
      n_observations, n_outside, n_dropped: all rows kept, those off the grid,
        and rows the reader dropped as non-finite.
    """

    cumulative: np.ndarray
    total: np.ndarray
    checkpoints: np.ndarray
    n_observations: int
    n_outside: int
    n_dropped: int


PAD_TO = 1 << 16  # chunks are padded to a multiple of this many rows


def stream_counts(chunks: Iterable[Tracks], grid: Grid, checkpoints, k: int = 8) -> StreamedCounts:
    """Counts of a stream of track chunks in file order (e.g. `iter_curated_csv(path, "mm")`).

    Memory is one chunk plus the count tensors, whatever the file's length;
    chunks are padded to a multiple of PAD_TO rows so the counting compiles
    for a few shapes only.
    Checkpoints beyond the end of the stream hold the counts of everything.
    """
    k = _check_k(k)
    checkpoints = np.asarray(checkpoints, np.int64)
    if checkpoints.ndim != 1 or checkpoints.size == 0 or np.any(np.diff(checkpoints) < 0) or np.any(checkpoints < 0):
        raise ValueError("checkpoints: expected a non-empty, non-decreasing 1-D array of counts >= 0")
    cumulative = np.zeros((checkpoints.size, *grid.shape, k), np.int64)
    total = np.zeros((*grid.shape, k), np.int64)
    offset = outside = dropped = 0
    for chunk in chunks:
        dropped += chunk.n_dropped
        if len(chunk) == 0:
            continue
        xy = pad_off_grid(grid, chunk.x, chunk.y, chunk.motion_angle, PAD_TO)
        counts = np.asarray(transition_counts(grid, *xy, k))
        total += counts
        outside += len(chunk) - int(counts.sum())
        if offset < checkpoints[-1]:
            cumulative += np.asarray(cumulative_counts(grid, *xy, checkpoints, k, index_offset=offset))
        offset += len(chunk)
    return StreamedCounts(cumulative, total, checkpoints, offset, outside, dropped)


def stream_curves(
    chunks: Iterable[Tracks], grid: Grid, checkpoints, priors: Mapping[str, object] | None = None,
    alpha: float | str = 5.0, missing: str = "uniform", k: int = 8,
) -> tuple[Curves, StreamedCounts]:
    """The paper's curves (models from the first n observations, scored on all) in one pass over a stream."""
    counts = stream_counts(chunks, grid, checkpoints, k)
    if counts.n_observations == 0:
        raise ValueError("stream_curves: the stream holds no observations")
    check_checkpoints_within(counts.checkpoints, counts.n_observations, "observations")
    curves = curves_from_counts(counts.cumulative, counts.total, counts.checkpoints, grid, counts.n_observations,
                                counts.n_observations, counts.n_outside, priors, alpha, missing)
    return curves, counts
