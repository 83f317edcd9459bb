import jax
import numpy as np
import pytest

from bff_jax import DEFAULT_ALPHA, DirichletMap, Grid, OccupancyMap, plots
from bff_jax.io.model_file import MODEL_FORMAT, load_model, save_model
from bff_jax.prior.inference import make_predict
from bff_jax.prior.nets import init_variables, tiny_config
from bff_jax.prior.prior_maps import PriorMap, default_batch, free_cells, prior_map
from bff_jax.prior.windows import windows_at

NET = tiny_config()


@pytest.fixture(scope="module")
def setup():
    rng = np.random.default_rng(3)
    occ = np.zeros((60, 80), bool)
    occ[:20] = True  # the lowest metre is a wall
    occ[30:35, 40:45] = rng.random((5, 5)) < 0.7
    occupancy = OccupancyMap.from_occupied(occ, origin=(1.0, -2.0), resolution=0.05)
    grid = Grid((1.0, -2.0), 1.0, (3, 4))
    variables = init_variables(NET, jax.random.key(1))
    return occupancy, grid, variables


def test_prior_map_matches_per_cell_inference(setup):
    occupancy, grid, variables = setup
    pm = prior_map(variables, NET, occupancy, grid, input_resolution=0.1, batch=5)
    assert pm.prior.shape == (3, 4, 8) and pm.prior.dtype == np.float32
    np.testing.assert_allclose(pm.prior.sum(-1), 1.0, atol=1e-6)
    assert pm.window_scale == 2 and pm.computed.all()
    predict = jax.jit(make_predict(NET))
    cx, cy = grid.cell_centres()
    for r in range(3):
        for c in range(4):
            w = windows_at(occupancy, [cx[r, c]], [cy[r, c]], 2, NET.window)
            np.testing.assert_allclose(pm.prior[r, c], predict(variables, w)[0], atol=1e-5)


def test_default_batch_and_bad_batches(setup):
    occupancy, grid, variables = setup
    assert jax.default_backend() == "cpu" and default_batch() == 4
    one = prior_map(variables, NET, occupancy, grid, input_resolution=0.1)  # 12 cells: three batches of 4
    np.testing.assert_allclose(one.prior, prior_map(variables, NET, occupancy, grid, 0.1, batch=5).prior, atol=1e-6)
    for bad in (0, -3, 2.5, True, "4"):
        with pytest.raises(ValueError, match="batch: windows per inference call, a whole number from 1 to 65,536"):
            prior_map(variables, NET, occupancy, grid, 0.1, batch=bad)


def test_free_cells_only(setup):
    occupancy, grid, variables = setup
    free = free_cells(occupancy, grid)
    np.testing.assert_array_equal(free[0], False)
    assert free[1:].all()
    pm = prior_map(variables, NET, occupancy, grid, input_resolution=0.1, cells="free")
    np.testing.assert_array_equal(pm.computed, free)
    np.testing.assert_allclose(pm.prior[0], 1 / 8)
    with pytest.raises(ValueError, match="cells"):
        prior_map(variables, NET, occupancy, grid, 0.1, cells="some")
    with pytest.raises(ValueError, match="whole multiple"):
        prior_map(variables, NET, occupancy, grid, 0.12)


@pytest.mark.parametrize(
    ("pixel", "cell", "shift"), [(0.1, 0.5, 0.0), (1.0, 0.5, 0.3), (0.3, 0.2, 0.05), (0.5, 0.5, 0.0)]
)
def test_free_cells_are_those_a_free_pixel_overlaps(pixel, cell, shift):
    rng = np.random.default_rng(4)
    occupied = rng.random((7, 9)) < 0.7
    occupancy = OccupancyMap.from_occupied(occupied, origin=(shift, -shift), resolution=pixel)
    grid = Grid((0.0, 0.0), cell, (int(7 * pixel / cell) + 2, int(9 * pixel / cell) + 2))
    want = np.zeros(grid.shape, bool)
    x0, y0 = occupancy.origin
    for r, c in zip(*np.nonzero(occupancy.values == 0)):
        px, py = x0 + c * pixel, y0 + r * pixel
        for i in range(grid.shape[0]):
            for j in range(grid.shape[1]):
                overlap_x = min(px + pixel, (j + 1) * cell) - max(px, j * cell)
                overlap_y = min(py + pixel, (i + 1) * cell) - max(py, i * cell)
                want[i, j] |= overlap_x > 1e-9 and overlap_y > 1e-9
    np.testing.assert_array_equal(free_cells(occupancy, grid), want)


def test_save_load_and_figures(setup, tmp_path):
    occupancy, grid, variables = setup
    pm = prior_map(variables, NET, occupancy, grid, 0.1, source={"checkpoint": "somewhere"})
    path = pm.save(tmp_path / "prior.npz")
    back = PriorMap.load(path)
    np.testing.assert_array_equal(back.prior, pm.prior)
    np.testing.assert_array_equal(back.computed, pm.computed)
    model = load_model(path)
    assert model.kind == "prior" and model.layout == MODEL_FORMAT and float(model.dirichlet.alpha) == DEFAULT_ALPHA
    assert back.grid == grid and back.window_scale == 2 and back.input_resolution == 0.1
    assert back.source["checkpoint"] == "somewhere" and back.source["net"] == NET.to_dict()
    plots.save_figure(plots.directions_figure(pm.prior, grid), tmp_path / "dirs.png")
    plots.save_figure(plots.map_of_dynamics_figure({"prior": pm.prior}, grid, occupancy), tmp_path / "arrows.png")
    assert (tmp_path / "dirs.png").stat().st_size > 1000 and (tmp_path / "arrows.png").stat().st_size > 1000


def test_load_rejects_other_files(tmp_path):
    (tmp_path / "x.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match=r"x\.npz: not a model file"):
        PriorMap.load(tmp_path / "x.npz")
    np.savez(tmp_path / "y.npz", prior=np.zeros((2, 2, 8)))
    with pytest.raises(ValueError, match=r"y\.npz: malformed model file: not a bff_jax model or prior map"):
        PriorMap.load(tmp_path / "y.npz")


def test_load_rejects_posteriors_and_models_without_the_network_fields(tmp_path):
    grid = Grid((0.0, 0.0), 1.0, (2, 3))
    prior = np.full((2, 3, 8), 1 / 8)
    save_model(tmp_path / "post.npz", DirichletMap.create(prior, 5.0, np.ones((2, 3, 8), np.int32)), grid, {})
    with pytest.raises(ValueError, match=r"post\.npz: not a prior map of the network \(a posterior with 48"):
        PriorMap.load(tmp_path / "post.npz")
    save_model(tmp_path / "bare.npz", DirichletMap.create(prior), grid, {})
    with pytest.raises(ValueError, match="lacks input_resolution, window_scale, cell_computed"):
        PriorMap.load(tmp_path / "bare.npz")


def test_the_exported_network_gives_the_jitted_networks_numbers(tmp_path):
    """With a compilation cache folder set, inference goes through jax.export (written once, read back later);
    the priors equal the plain jitted network's, and a damaged export file is exported again."""
    from bff_jax.prior import inference

    net = NET
    variables = init_variables(net, jax.random.key(3))
    windows = np.random.default_rng(0).random((4, net.window, net.window, 1)).astype(np.float32)
    plain = np.asarray(inference.jitted_predict(net)(variables, windows))
    first = np.asarray(inference.cached_predict(net, variables, 4, tmp_path)(variables, windows))
    (export,) = tmp_path.glob(f"*{inference.EXPORT_SUFFIX}")
    again = np.asarray(inference.cached_predict(net, variables, 4, tmp_path)(variables, windows))
    export.write_bytes(b"damaged")
    redone = np.asarray(inference.cached_predict(net, variables, 4, tmp_path)(variables, windows))
    for got in (first, again, redone):
        np.testing.assert_allclose(got, plain, atol=1e-6)
    assert export.stat().st_size > 100  # written again


def test_batches_report_compilation_apart_from_the_bar(capsys):
    from bff_jax.prior.inference import batched

    inputs = np.arange(10.0).reshape(10, 1)
    out = batched(jax.jit(lambda w: 2 * w), inputs, 4, progress="prior map")
    np.testing.assert_array_equal(out, 2 * inputs)  # three batches, the last padded and cut
    err = capsys.readouterr().err
    assert "prior map: compiling, with the first of 3 batches" in err and "compiled and ran the first batch" in err
    assert "0/2 [" in err  # the bar counts the batches after the first
    assert batched(jax.jit(lambda w: w), inputs[:0], 4).shape == (0,)
