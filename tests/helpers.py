"""Plain-loop references the vectorized code is checked against."""

import math
import os

import jax
import jax.numpy as jnp
import numpy as np

# On CI (CI=true) the scenes extra and ../shared/data are there: a test that needs them fails rather than skips.
ON_CI = os.environ.get("CI", "").lower() == "true"


def assert_trees_close(a, b, rtol=0.0, atol=0.0, what="tree"):
    """Same structure (keys, nesting, leaf count) and every pair of leaves equal within rtol/atol."""
    ta, tb = jax.tree_util.tree_structure(a), jax.tree_util.tree_structure(b)
    assert ta == tb, f"{what}: structures differ: {ta} vs {tb}"
    pairs = zip(jax.tree_util.tree_leaves_with_path(a), jax.tree_util.tree_leaves(b), strict=True)
    for (path, x), y in pairs:
        np.testing.assert_allclose(x, y, rtol=rtol, atol=atol, err_msg=f"{what} {jax.tree_util.keystr(path)}")


def loop_bin(angle, k):
    width = 2 * math.pi / k
    return int(math.floor(((angle % (2 * math.pi)) + width / 2) / width)) % k


def loop_cell(grid, x, y):
    r = math.floor((y - grid.origin[1]) / grid.resolution)
    c = math.floor((x - grid.origin[0]) / grid.resolution)
    rows, cols = grid.shape
    return (r, c) if 0 <= r < rows and 0 <= c < cols else None


def loop_counts(grid, x, y, a, k):
    q = np.zeros((*grid.shape, k), np.int64)
    for xi, yi, ai in zip(x, y, a, strict=True):
        cell = loop_cell(grid, xi, yi)
        if cell is not None:
            q[cell[0], cell[1], loop_bin(ai, k)] += 1
    return q


def loop_likelihood(model, grid, x, y, a, missing="uniform"):
    k = model.shape[-1]
    total, n = 0.0, 0
    for xi, yi, ai in zip(x, y, a, strict=True):
        cell = loop_cell(grid, xi, yi)
        if cell is None or model[cell].sum() == 0:
            if missing == "skip":
                continue
            total += 1.0 / k if missing == "uniform" else 0.0
        else:
            total += model[cell][loop_bin(ai, k)]
        n += 1
    return total / n if n else float("nan")


def loop_posterior(prior, counts, alpha):
    out = np.empty(counts.shape)
    alpha = np.broadcast_to(alpha, counts.shape[:-1])
    for idx in np.ndindex(counts.shape[:-1]):
        q, a = counts[idx], alpha[idx]
        n = q.sum()
        out[idx] = prior[idx] if n + a == 0 else (q + a * prior[idx]) / (n + a)
    return out


def random_points(rng, grid, n, margin=3.0):
    x0, x1, y0, y1 = grid.extent
    x = rng.uniform(x0 - margin, x1 + margin, n)
    y = rng.uniform(y0 - margin, y1 + margin, n)
    a = rng.uniform(-7, 7, n)
    return x, y, a


def random_prior(rng, shape, k):
    p = rng.gamma(0.5, size=(*shape, k))
    return p / p.sum(axis=-1, keepdims=True)


def transform_window(window, flip_x, flip_y, quarter_turns):
    """One (h, w, c) window, rows bottom-up: flips, then counter-clockwise quarter turns."""
    window = jnp.where(flip_x, window[:, ::-1], window)
    window = jnp.where(flip_y, window[::-1], window)
    # With rows bottom-up, a counter-clockwise turn in the world is new[r, c] = old[w - 1 - c, r].
    turns = [window, *(jnp.rot90(window, k=-q, axes=(0, 1)) for q in (1, 2, 3))]
    return jax.lax.select_n(quarter_turns, *turns)


def transform_target(target, flip_x, flip_y, quarter_turns):
    """(k,) distribution moved with its window: new[perm[i]] = old[i]."""
    k = target.shape[-1]
    i = jnp.arange(k)
    i = jnp.where(flip_x, (k // 2 - i) % k, i)
    i = jnp.where(flip_y, (-i) % k, i)
    perm = (i + quarter_turns * (k // 4)) % k
    return jnp.zeros_like(target).at[perm].set(target)
