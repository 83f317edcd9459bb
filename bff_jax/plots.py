"""Figures: maps of dynamics as arrows over the occupancy map, and likelihood curves."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from bff_jax import heldout
from bff_jax._checks import real_array, whole
from bff_jax._files import as_path, atomic_path
from bff_jax.directions import bin_vectors
from bff_jax.errors import InputError
from bff_jax.floor_field import floor_field, transition_counts
from bff_jax.grid import Grid, check_grid
from bff_jax.io.maps import OccupancyMap
from bff_jax.likelihood import FF, UNIFORM, Curves
from bff_jax.scores import LABELS

MAX_DPI = 1200  # dots per inch at most: a print's resolution


def save_figure(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Write a figure as PNG atomically."""
    if not isinstance(fig, Figure):
        raise InputError(f"fig: a matplotlib Figure, got {type(fig).__name__}")
    path = as_path(path, "save_figure: path")
    if not whole(dpi, 10, MAX_DPI):
        raise InputError(f"dpi: a whole number of dots per inch from 10 to {MAX_DPI}, got {dpi!r:.60}")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi, bbox_inches="tight")
    return path


def draw_occupancy(ax, occupancy: OccupancyMap, box=None):
    """Occupied pixels dark, free white, unknown grey; world metres on the axes."""
    shade = np.where(occupancy.occupied, 0.2, np.where(occupancy.unknown, 0.7, 1.0))
    ax.imshow(shade, origin="lower", extent=occupancy.grid.extent, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    if box is not None:
        ax.set_xlim(box[0], box[2])
        ax.set_ylim(box[1], box[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


MAX_ARROW_CELLS = 20_000  # cells drawn with arrows at most; a larger view is drawn in blocks of cells


def draw_arrows(ax, model, grid: Grid, box=None, color="tab:red", scale: float = 0.9) -> int:
    """One arrow per cell and direction, length proportional to its probability.

    A view of more than `MAX_ARROW_CELLS` cells is drawn in square blocks of
    cells (`block_means`), one arrow per block and direction: the figure stays
    readable, and its memory bounded, on any grid.

    Args:
      model: (rows, cols, k) probabilities on `grid`; rows summing to 0 are not drawn.
      box: optional (x_min, y_min, x_max, y_max) in metres; cells outside are skipped.

    Returns:
      The side of the blocks, in cells (1: every cell drawn).
    """
    model = _model_on(model, grid, "draw_arrows")
    if box is not None:
        box = tuple(real_array(box, "box", shape=(4,)))
        model, grid = _cells_in_box(model, grid, box)
    block = max(1, math.ceil(math.sqrt(grid.n_cells / MAX_ARROW_CELLS))) if model.size else 1
    if block > 1:
        model, grid = block_means(model, grid, block)
    k = model.shape[-1]
    cx, cy = grid.cell_centres() if model.size else (np.zeros(model.shape[:2]), np.zeros(model.shape[:2]))
    keep = model.sum(-1) > 0
    vec = bin_vectors(k)
    length = model[keep] * grid.resolution * scale
    x = np.repeat(cx[keep][:, None], k, 1)
    y = np.repeat(cy[keep][:, None], k, 1)
    ax.quiver(
        x.ravel(),
        y.ravel(),
        (length * vec[:, 0]).ravel(),
        (length * vec[:, 1]).ravel(),
        angles="xy",
        scale_units="xy",
        scale=1,
        color=color,
        width=0.004,
        headwidth=3,
        headlength=3,
    )
    return block


def _model_on(model, grid: Grid, what: str) -> np.ndarray:
    """(rows, cols, k) float64 probabilities on `grid`, or InputError naming `what` and the mismatch."""
    check_grid(grid)
    model = real_array(model, f"{what}: model")
    if model.ndim != 3 or model.shape[:2] != grid.shape or model.shape[2] < 1:
        raise InputError(f"{what}: model of shape {model.shape} is not (rows, cols, k) on the grid {grid.shape}")
    return model


def _cells_in_box(model: np.ndarray, grid: Grid, box) -> tuple[np.ndarray, Grid]:
    """The cells whose centre lies in box (x_min, y_min, x_max, y_max), and their grid ((0, 0, k) if none)."""
    ox, oy = grid.origin
    res = grid.resolution
    rows, cols = grid.shape
    c0 = max(0, math.ceil((box[0] - ox) / res - 0.5))
    c1 = min(cols, math.floor((box[2] - ox) / res - 0.5) + 1)
    r0 = max(0, math.ceil((box[1] - oy) / res - 0.5))
    r1 = min(rows, math.floor((box[3] - oy) / res - 0.5) + 1)
    if c1 <= c0 or r1 <= r0:
        return model[:0, :0], grid
    return model[r0:r1, c0:c1], Grid((ox + c0 * res, oy + r0 * res), res, (r1 - r0, c1 - c0))


def block_means(model, grid: Grid, block: int) -> tuple[np.ndarray, Grid]:
    """The mean of each `block` x `block` square of cells (over its cells with a model), on the coarser grid.

    Args:
      model: (rows, cols, k) probabilities; all-zero rows have no model.

    Returns:
      (ceil(rows / block), ceil(cols / block), k) float64 means (all zero for a block without a model),
      and their grid.
    """
    model = _model_on(model, grid, "block_means")
    rows, cols, k = model.shape
    if not whole(block, 1):
        raise InputError(f"block: a whole number of cells >= 1, got {block!r:.60}")
    block = min(int(block), max(rows, cols))  # one block holds the whole grid already
    padded = np.pad(model, ((0, -rows % block), (0, -cols % block), (0, 0)))
    r, c = padded.shape[0] // block, padded.shape[1] // block
    sums = padded.reshape(r, block, c, block, k).sum((1, 3))
    n = (padded.sum(-1) > 0).reshape(r, block, c, block).sum((1, 3))
    means = sums / np.maximum(n, 1)[..., None]
    return means, Grid(grid.origin, grid.resolution * block, (r, c))


def map_of_dynamics_figure(
    panels: Mapping[str, np.ndarray], grid: Grid, occupancy: OccupancyMap | None = None, box=None, title=None
) -> Figure:
    """Side-by-side arrow plots, one per named (rows, cols, k) model (the paper's Fig. 4)."""
    fig = Figure(figsize=(4.2 * len(panels), 4.4))
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (name, model) in zip(axes, panels.items()):
        if occupancy is not None:
            draw_occupancy(ax, occupancy, box)
        elif box is not None:
            ax.set_xlim(box[0], box[2])
            ax.set_ylim(box[1], box[3])
        block = draw_arrows(ax, model, grid, box)
        ax.set_title(name if block == 1 else f"{name}\narrows: means of {block} x {block} cells")
        ax.set_aspect("equal")
    if title:
        fig.suptitle(title)
    return fig


_FIXED_COLOURS = ("tab:purple", "tab:brown", "tab:pink", "tab:olive")


def curves_figure(
    curves: Mapping[str, Curves],
    titles: Sequence[str] | None = None,
    people: Mapping[str, np.ndarray] | None = None,
    fixed: Mapping[str, Mapping[str, float]] | None = None,
) -> Figure:
    """One panel per environment: L against n for each model, upper bound dashed (the paper's Fig. 3).

    `people` gives, per environment, the (T,) number of people the first n
    observations hold, drawn as a second axis on top; `fixed`, per
    environment, the L of maps that do not learn from n (label -> L),
    drawn as dotted lines.
    """
    fig = Figure(figsize=(6 * len(curves), 4.2), layout="constrained")
    axes = fig.subplots(1, len(curves), squeeze=False)[0]
    for i, (ax, (env, c)) in enumerate(zip(axes, curves.items())):
        for name, values in c.values.items():
            style = {"color": "black", "lw": 1.5} if name == FF else {}
            if name == UNIFORM:
                style = {"color": "tab:gray", "ls": "-."}
            ax.plot(c.n, values, label=name, **style)
        ax.axhline(c.upper_bound, color="black", ls="--", lw=1, label="upper bound")
        for j, (label, value) in enumerate(((fixed or {}).get(env) or {}).items()):
            ax.axhline(value, ls=":", lw=1.8, color=_FIXED_COLOURS[j % len(_FIXED_COLOURS)], label=label.split(" (")[0])
        ax.set_xlabel("observations used n")
        ax.set_ylabel("average likelihood L")
        ax.set_title(titles[i] if titles else env)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
        if people is not None and env in people:
            _people_axis(ax, np.asarray(c.n, float), np.asarray(people[env], float))
    return fig


def _people_axis(ax, n: np.ndarray, people: np.ndarray):
    """A top axis reading the people behind n (linear between the curve's points)."""
    if n.size < 2 or np.any(np.diff(n) <= 0) or np.any(np.diff(people) < 0):
        return
    top = ax.secondary_xaxis("top", functions=(lambda v: np.interp(v, n, people), lambda p: np.interp(p, people, n)))
    top.xaxis.set_major_locator(MaxNLocator(5, integer=True))
    top.set_xlabel("people (trajectories) behind n")


def heldout_figure(
    curves: Mapping[str, heldout.HeldoutCurves],
    titles: Sequence[str] | None = None,
    score: str = "log",
    fixed: Mapping[str, Mapping[str, float]] | None = None,
    models: Sequence[str] | None = None,
) -> Figure:
    """One panel per scene: a held-out score against the pool people n the models were built from.

    `models` names the curves to draw (default all).
    The people axis is linear up to 1 and logarithmic beyond (n = 0 shows the
    priors alone); the evaluation people's own floor field is dashed; the
    raw floor field's log score is drawn only where it is finite (the legend
    counts the sizes where it is not). `fixed` adds maps that do not learn
    from n (label -> score) as dotted lines.
    """
    fig = Figure(figsize=(9.5 * len(curves), 4.6), layout="constrained")
    axes = fig.subplots(1, len(curves), squeeze=False)[0]
    for i, (ax, (scene, c)) in enumerate(zip(axes, curves.items())):
        for name, row in c.scores.items():
            if models is not None and name not in models:
                continue
            values = np.asarray(row[score], float)
            style = {"color": "black", "lw": 1.5} if name == heldout.FF else {}
            if name == heldout.UNIFORM:
                style = {"color": "tab:gray", "ls": "-."}
            elif name in (heldout.FF_ONE, heldout.FF_EB):
                style = {"color": "black", "lw": 1.0, "ls": ":" if name == heldout.FF_ONE else "--"}
            infinite = int(np.sum(~np.isfinite(values)))
            label = name + (f" (-inf at {infinite} of {values.size} sizes)" if infinite else "")
            ax.plot(c.people, np.where(np.isfinite(values), values, np.nan), marker=".", label=label, **style)
        ax.axhline(c.upper[score], color="tab:red", ls="--", lw=1, label="evaluation people's own FF")
        for j, (label, value) in enumerate(((fixed or {}).get(scene) or {}).items()):
            colour = _FIXED_COLOURS[j % len(_FIXED_COLOURS)]
            if isinstance(value, (int, float)) and np.isfinite(value):
                ax.axhline(value, ls=":", lw=1.8, color=colour, label=label)
            else:
                ax.plot([], [], ls=":", lw=1.8, color=colour, label=f"{label}: {value} (off the axis)")
        ax.set_xscale("symlog", linthresh=1)
        ax.set_xlim(0, max(1, int(c.people[-1])))
        ax.set_xlabel("pool people the models are built from")
        ax.set_ylabel(f"held-out {LABELS[score]}")
        ax.set_title(titles[i] if titles else scene)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def loss_figure(history: Sequence[Mapping[str, float]]) -> Figure:
    """Training and validation loss per epoch."""
    keys = ("epoch", "train_loss", "val_loss")
    if not all(isinstance(h, Mapping) and all(key in h for key in keys) for h in history):
        raise InputError(f"history: one mapping per epoch with {', '.join(keys)} (train's history)")
    fig = Figure(figsize=(5.5, 3.8))
    ax = fig.subplots()
    epochs = [h["epoch"] for h in history]
    ax.plot(epochs, [h["train_loss"] for h in history], marker=".", label="train (augmented)")
    ax.plot(epochs, [h["val_loss"] for h in history], marker=".", label="validation")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend()
    return fig


DIRECTION_NAMES_8 = ("E", "NE", "N", "NW", "W", "SW", "S", "SE")


def directions_figure(prior, grid: Grid, title: str | None = None) -> Figure:
    """One image per direction bin of a (rows, cols, k) map, shared colour scale."""
    prior = _model_on(prior, grid, "directions_figure")
    k = prior.shape[-1]
    names = DIRECTION_NAMES_8 if k == 8 else [f"bin {i}" for i in range(k)]
    cols = min(k, 4)
    rows = -(-k // cols)
    fig = Figure(figsize=(3.6 * cols, 3.0 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    vmax = float(prior.max()) if prior.size else 1.0
    for i, ax in enumerate(axes):
        if i >= k:
            ax.set_axis_off()
            continue
        im = ax.imshow(prior[..., i], origin="lower", extent=grid.extent, vmin=0, vmax=vmax, cmap="viridis")
        ax.set_title(names[i])
    fig.colorbar(im, ax=axes.tolist(), shrink=0.8, label="probability")
    if title:
        fig.suptitle(title)
    return fig


def scene_figure(occupancy: OccupancyMap, tracks, title: str, n_people: int = 60, seed: int = 0) -> Figure:
    """Occupancy map, a sample of trajectories, and the 1 m floor field as arrows."""
    x0, x1, y0, y1 = occupancy.grid.extent
    grid = Grid.covering(x0, y0, x1, y1, 1.0)
    fig = Figure(figsize=(14, 6.5))
    left, right = fig.subplots(1, 2)
    rng = np.random.default_rng(seed)
    people = rng.choice(
        np.unique(tracks.person_id), size=min(n_people, np.unique(tracks.person_id).size), replace=False
    )
    draw_occupancy(left, occupancy)
    for p in people:
        sel = tracks.person_id == p
        order = np.argsort(tracks.time[sel])
        left.plot(tracks.x[sel][order], tracks.y[sel][order], lw=0.8, alpha=0.8)
    left.set_title(f"{title}: {len(people)} of {np.unique(tracks.person_id).size} trajectories")
    draw_occupancy(right, occupancy)
    ff = floor_field(transition_counts(grid, tracks.x, tracks.y, tracks.motion_angle))
    draw_arrows(right, ff, grid)
    right.set_title("floor field at 1 m")
    return fig


def uncertainty_figure(
    variance, entropy, information_gain, grid: Grid, occupancy: OccupancyMap | None = None
) -> Figure:
    """Per cell: posterior variance (summed over directions), Dirichlet entropy, and expected
    information gain: where the map is least sure, and where one more observed person would teach it most."""
    fig = Figure(figsize=(18, 5), layout="constrained")
    panels = (
        (variance, "posterior variance (sum over directions)"),
        (entropy, "Dirichlet entropy [nats]"),
        (information_gain, "expected information gain [nats]: collect data here"),
    )
    for ax, (values, title) in zip(fig.subplots(1, 3), panels):
        im = ax.imshow(np.asarray(values), origin="lower", extent=grid.extent, cmap="magma")
        if occupancy is not None:
            walls = np.ma.masked_where(~occupancy.occupied, np.ones(occupancy.grid.shape))
            ax.imshow(
                walls,
                origin="lower",
                extent=occupancy.grid.extent,
                cmap="Greys",
                vmin=0,
                vmax=1,
                interpolation="nearest",
                alpha=0.6,
            )
        fig.colorbar(im, ax=ax, shrink=0.8)
        ax.set_title(title)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    return fig


def corpus_figure(buildings, columns: int = 8) -> Figure:
    """Every corpus building: its map and the 1 m floor field of its counts, titled with name and role."""
    rows = max(1, -(-len(buildings) // columns))
    fig = Figure(figsize=(2.6 * columns, 2.6 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, columns)).ravel()
    for ax, b in zip(axes, buildings):
        draw_occupancy(ax, b.occupancy)
        draw_arrows(ax, floor_field(b.counts), b.grid, scale=0.8)
        ax.set_title(f"{b.name} ({b.role})", fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
    for ax in axes[len(buildings) :]:
        ax.set_axis_off()
    return fig


MAX_FUTURES_DRAWN = 50  # a panel's futures drawn at most (thousands of lines take minutes to lay out)
PANEL_REACH = 1e4  # metres from a panel's median point that set its extent


def futures_figure(occupancy: OccupancyMap | None, observed, truth, predicted, titles: Sequence[str]) -> Figure:
    """A panel per person: observed rows (black), the truth (green), the sampled futures (red; the first
    `MAX_FUTURES_DRAWN`).

    Args:
      observed: per person an (n, 2) array of observed positions; truth: (people, steps, 2) (NaN past the
        track); predicted: (people, samples, steps, 2).
    """
    people = len(titles)
    cols = min(people, 3)
    rows = -(-people // cols)
    fig = Figure(figsize=(4.2 * cols, 4.2 * rows))
    axes = np.atleast_1d(fig.subplots(rows, cols)).ravel()
    for ax in axes[people:]:
        ax.set_axis_off()
    for i, ax in enumerate(axes[:people]):
        points = np.concatenate([observed[i], truth[i], predicted[i].reshape(-1, 2)])
        points = points[np.isfinite(points).all(-1)]  # futures that ended are NaN
        near = points[(np.abs(points - np.median(points, 0)) < PANEL_REACH).all(-1)]  # a wild row off the panel
        lo, hi = near.min(0) - 1.0, near.max(0) + 1.0
        if not (hi - lo > 0).all():  # coordinates so large that a metre is below their rounding
            ax.text(0.5, 0.5, "positions too large to draw", ha="center", va="center", transform=ax.transAxes)
            ax.set_title(titles[i], fontsize=9)
            continue
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        if occupancy is not None:
            draw_occupancy(ax, occupancy, (lo[0], lo[1], hi[0], hi[1]))
        for s in range(min(predicted.shape[1], MAX_FUTURES_DRAWN)):
            ax.plot(predicted[i, s, :, 0], predicted[i, s, :, 1], color="tab:red", lw=0.6, alpha=0.5)
        ax.plot(truth[i, :, 0], truth[i, :, 1], color="tab:green", lw=2, label="truth")
        ax.plot(observed[i][:, 0], observed[i][:, 1], "k.-", lw=1.5, label="observed")
        ax.set_aspect("equal")
        ax.set_title(titles[i], fontsize=9)
    axes[0].legend(loc="best", fontsize=8)
    return fig
