"""Arrow figures: every cell drawn on small grids, block means on large ones, a box cropping the cells."""

import numpy as np
from matplotlib.figure import Figure

from bff_jax import Grid, plots


def _quiver(ax):
    (arrows,) = ax.collections
    return arrows


def test_block_means_match_a_loop(rng):
    model = rng.dirichlet(np.ones(8), (7, 5))
    model[0, :2] = 0  # cells without a model do not dilute their block's mean
    model[6, 4] = 0
    grid = Grid((10.0, -3.0), 0.5, (7, 5))
    means, coarse = plots.block_means(model, grid, 3)
    assert means.shape == (3, 2, 8) and coarse == Grid((10.0, -3.0), 1.5, (3, 2))
    for r in range(3):
        for c in range(2):
            cells = [model[i, j] for i in range(3 * r, min(3 * r + 3, 7)) for j in range(3 * c, min(3 * c + 3, 5))]
            cells = [p for p in cells if p.sum() > 0]
            want = np.mean(cells, axis=0) if cells else np.zeros(8)
            np.testing.assert_allclose(means[r, c], want, rtol=1e-12)


def test_a_large_grid_is_drawn_in_blocks_a_small_one_cell_by_cell(rng, monkeypatch):
    monkeypatch.setattr(plots, "MAX_ARROW_CELLS", 100)
    grid = Grid((0.0, 0.0), 1.0, (30, 40))
    model = rng.dirichlet(np.ones(8), grid.shape)
    ax = Figure().subplots()
    assert plots.draw_arrows(ax, model, grid) == 4  # 1,200 cells in 4 x 4 blocks: 8 x 10 of them
    assert len(_quiver(ax).get_offsets()) == 8 * 10 * 8
    ax = Figure().subplots()
    assert plots.draw_arrows(ax, model, grid, box=(10.0, 10.0, 15.0, 14.0)) == 1  # cells centred in the box
    offsets = np.asarray(_quiver(ax).get_offsets())
    assert len(offsets) == 5 * 4 * 8
    assert offsets[:, 0].min() == 10.5 and offsets[:, 0].max() == 14.5 and offsets[:, 1].max() == 13.5
    ax = Figure().subplots()
    assert plots.draw_arrows(ax, model, grid, box=(100.0, 100.0, 110.0, 110.0)) == 1
    assert len(_quiver(ax).get_offsets()) == 0
    fig = plots.map_of_dynamics_figure({"m": model}, grid)
    assert fig.axes[0].get_title() == "m\narrows: means of 4 x 4 cells"
