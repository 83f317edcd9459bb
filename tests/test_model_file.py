"""Model files: one versioned layout for priors and posteriors, the layouts of bff_jax 0.2, and bad files."""

import json

import numpy as np
import pytest

from bff_jax import DirichletMap, Grid
from bff_jax.io.model_file import (
    LEGACY_MODEL_FORMAT,
    LEGACY_PRIOR_MAP,
    MODEL_FORMAT,
    export_csv,
    load_model,
    save_model,
)

GRID = Grid((100.0, -20.0), 0.5, (2, 3))


@pytest.fixture
def dirichlet(rng):
    prior = rng.dirichlet(np.ones(8), (2, 3)).astype(np.float32)
    counts = rng.integers(0, 9, (2, 3, 8)).astype(np.int32)
    return DirichletMap.create(prior, rng.uniform(0.5, 9, (2, 3)), counts)


def test_round_trip_keeps_the_dirichlet_bit_for_bit(dirichlet, tmp_path):
    cells = {"computed": np.array([[True, False, True], [True, True, False]]), "score": np.ones((2, 3, 4))}
    path = save_model(tmp_path / "m.npz", dirichlet, GRID, {"made": "here"}, cells=cells)
    model = load_model(path)
    assert model.grid == GRID and model.provenance == {"made": "here"} and model.layout == MODEL_FORMAT
    for name in ("prior", "alpha", "counts"):
        a, b = np.asarray(getattr(model.dirichlet, name)), np.asarray(getattr(dirichlet, name))
        assert a.dtype == b.dtype and a.shape == b.shape, name
        np.testing.assert_array_equal(a, b, err_msg=name)
    assert model.cells.keys() == cells.keys()
    for name, value in cells.items():
        np.testing.assert_array_equal(model.cells[name], value)
    assert model.kind == "posterior" and model.n_observations == int(np.asarray(dirichlet.counts).sum())
    assert model.probabilities.shape == (2, 3, 8) and model.probabilities.dtype == np.float32
    np.testing.assert_allclose(model.probabilities, dirichlet.mean(), rtol=1e-6)
    with np.load(path) as z:
        assert str(z["format"]) == MODEL_FORMAT and "cell_computed" in z.files


def test_a_prior_has_no_counts_and_a_scalar_alpha(rng, tmp_path):
    prior = DirichletMap.create(rng.dirichlet(np.ones(4), (2, 3)), 2.5)
    model = load_model(save_model(tmp_path / "p.npz", prior, GRID, {}))
    assert model.kind == "prior" and model.n_observations == 0 and model.k == 4
    assert np.shape(model.dirichlet.alpha) == () and float(model.dirichlet.alpha) == 2.5
    np.testing.assert_allclose(model.probabilities, prior.prior, rtol=1e-6)


def test_save_rejects_what_does_not_fit_the_grid(dirichlet, tmp_path):
    with pytest.raises(ValueError, match=r"prior of shape \(1, 3, 8\) does not fit the grid \(2, 3\)"):
        save_model(tmp_path / "x.npz", DirichletMap.create(dirichlet.prior[:1]), GRID, {})
    with pytest.raises(ValueError, match="alpha must be a scalar or of shape"):
        save_model(tmp_path / "x.npz", dirichlet.with_alpha(np.ones(3)), GRID, {})
    with pytest.raises(ValueError, match="cell array 'bad'"):
        save_model(tmp_path / "x.npz", dirichlet, GRID, {}, cells={"bad": np.ones((3, 2))})
    assert not list(tmp_path.iterdir())


def write_v1(path, **fields):
    """A file as bff_jax 0.2's save_model wrote it."""
    base = dict(origin=np.array(GRID.origin), resolution=np.array(GRID.resolution), shape=np.array(GRID.shape))
    np.savez_compressed(path, **base, **fields)
    return path


def test_layouts_of_bff_jax_0_2_still_load(dirichlet, tmp_path):
    prior, counts, alpha = (np.asarray(v) for v in (dirichlet.prior, dirichlet.counts, dirichlet.alpha))
    v1 = dict(k=np.array(8), format=np.array(LEGACY_MODEL_FORMAT), provenance=np.array(json.dumps({"map": "m"})))
    old_prior = write_v1(tmp_path / "prior1.npz", probabilities=prior, kind=np.array("prior"), **v1)
    old_post = write_v1(
        tmp_path / "post1.npz",
        probabilities=np.asarray(dirichlet.mean()),
        kind=np.array("posterior"),
        prior=prior,
        counts=counts,
        alpha=alpha,
        variance=np.zeros((2, 3)),
        entropy=np.zeros((2, 3)),
        information_gain=np.zeros((2, 3)),
        computed=np.ones((2, 3), bool),
        **v1,
    )
    old_map = write_v1(
        tmp_path / "map1.npz",
        prior=prior,
        computed=np.ones((2, 3), bool),
        input_resolution=np.array(0.4),
        window_scale=np.array(4),
        format_version=np.array(1),
        source=np.array(json.dumps({"checkpoint": "c"})),
    )
    a = load_model(old_prior)
    assert a.layout == LEGACY_MODEL_FORMAT and a.kind == "prior" and float(a.dirichlet.alpha) == 5.0
    np.testing.assert_array_equal(a.dirichlet.prior, prior)
    assert a.provenance == {"map": "m", "alpha_default": 5.0}
    b = load_model(old_post)
    assert b.layout == LEGACY_MODEL_FORMAT and b.kind == "posterior" and b.cells.keys() == {"computed"}
    np.testing.assert_array_equal(b.dirichlet.counts, counts)
    np.testing.assert_array_equal(b.dirichlet.alpha, alpha)
    np.testing.assert_allclose(b.probabilities, dirichlet.mean(), rtol=1e-6)
    c = load_model(old_map)
    assert c.layout == LEGACY_PRIOR_MAP and c.provenance["input_resolution"] == 0.4
    assert c.provenance["window_scale"] == 4 and c.provenance["checkpoint"] == "c"
    resaved = load_model(save_model(tmp_path / "new.npz", b.dirichlet, b.grid, b.provenance, b.cells))
    assert resaved.layout == MODEL_FORMAT
    np.testing.assert_array_equal(resaved.dirichlet.counts, counts)


def test_old_files_without_a_dirichlet_say_how_to_remake_them(tmp_path):
    ff = write_v1(
        tmp_path / "ff.npz",
        probabilities=np.zeros((2, 3, 8)),
        kind=np.array("floor field"),
        format=np.array(LEGACY_MODEL_FORMAT),
    )
    with pytest.raises(
        ValueError, match=r"ff\.npz: .*kind 'floor field'.*make it again with `bff prior` / `bff update`"
    ):
        load_model(ff)


def test_layouts_of_bff_jax_0_2_are_read_as_strictly_as_the_current_one(dirichlet, tmp_path):
    prior = np.asarray(dirichlet.prior)
    good_map = dict(prior=prior, format_version=np.array(1), source=np.array(json.dumps({"checkpoint": "c"})))
    v1 = dict(probabilities=prior, provenance=np.array("{}"))  # no format field: 0.2's earliest files
    assert load_model(write_v1(tmp_path / "plain.npz", **v1)).layout == LEGACY_MODEL_FORMAT
    for name, fields, message in (
        ("version.npz", good_map | {"format_version": np.array(99)}, "format_version array.99.*version 1"),
        ("extra_map.npz", good_map | {"mystery": np.ones(3)}, "unknown fields mystery for a file of bff_jax 0.2"),
        ("extra_v1.npz", v1 | {"mystery": np.ones(3)}, "unknown fields mystery for a file of bff_jax 0.2"),
        ("nan.npz", v1 | {"provenance": np.array('{"a": NaN}')}, "'provenance' is not valid JSON: NaN is not JSON"),
        ("inf.npz", good_map | {"source": np.array('{"a": -Infinity}')}, "'source' is not valid JSON"),
        ("scale.npz", v1 | {"window_scale": np.arange(3)}, "'window_scale' must be one positive number"),
        ("res.npz", good_map | {"input_resolution": np.array(np.nan)}, "'input_resolution' must be one positive"),
    ):
        with pytest.raises(ValueError, match=rf"{name}: malformed model file: .*{message}"):
            load_model(write_v1(tmp_path / name, **fields))


def test_newer_and_foreign_layouts_are_refused(dirichlet, tmp_path):
    path = save_model(tmp_path / "m.npz", dirichlet, GRID, {})
    with np.load(path) as z:
        fields = dict(z)
    for name, change, message in (
        ("newer.npz", {"format": np.array("bff_jax.model/9")}, "layout bff_jax.model/9.*upgrade bff_jax"),
        ("other.npz", {"format": np.array("somebody.else/1")}, "unknown format 'somebody.else/1'"),
        ("extra.npz", {"mystery": np.ones(3)}, r"unknown fields mystery \(further per-cell arrays are named cell_\*\)"),
        ("json.npz", {"provenance": np.array("{not json")}, "field 'provenance' is not valid JSON"),
        ("list.npz", {"provenance": np.array("[1, 2]")}, "field 'provenance' is not a JSON object"),
        ("text.npz", {"prior": np.array("x")}, "field 'prior' is not real numbers"),
        ("bools.npz", {"counts": np.ones((2, 3, 8), bool)}, "field 'counts' is not real numbers"),
        ("negative.npz", {"counts": -np.ones((2, 3, 8))}, "counts: must be from 0 to 2,147,483,647"),
        ("fraction.npz", {"counts": np.full((2, 3, 8), 0.4)}, "counts: must be whole numbers of observations"),
        ("huge.npz", {"counts": np.full((2, 3, 8), 1e30)}, "counts: must be from 0 to 2,147,483,647, got 1e"),
        ("wide.npz", {"counts": np.full((2, 3, 8), 2**32 + 5, np.int64)}, "counts: must be from 0 to 2,147,483,647"),
        ("complex.npz", {"prior": fields["prior"] + 0.5j}, r"field 'prior' is not real numbers \(complex"),
        ("alpha.npz", {"alpha": np.array(-1.0)}, "alpha: must be >= 0"),
        ("sums.npz", {"prior": fields["prior"] * 1.5}, r"rows do not sum to 1.*the first at cell \(0, 0\)"),
        ("nan.npz", {"prior": np.where(np.arange(8) == 2, np.nan, fields["prior"])}, "NaN"),
        ("gridshape.npz", {"shape": np.array([3, 3])}, r"prior of shape \(2, 3, 8\) does not fit the grid \(3, 3\)"),
        ("gridtype.npz", {"shape": np.array([2.5, 3])}, "grid field shape is not integer"),
        ("alphashape.npz", {"alpha": np.ones(3)}, "alpha of shape"),
        ("cell.npz", {"cell_x": np.ones(4)}, "cell array 'x' of shape"),
    ):
        np.savez(tmp_path / name, **(fields | change))
        with pytest.raises(ValueError, match=rf"{name.replace('.', '.')}: .*{message}"):
            load_model(tmp_path / name)
    np.savez(tmp_path / "lacks.npz", **{k: v for k, v in fields.items() if k != "counts"})
    with pytest.raises(ValueError, match=r"lacks\.npz: malformed model file: lacks counts"):
        load_model(tmp_path / "lacks.npz")


def test_export_csv(dirichlet, tmp_path):
    model = load_model(save_model(tmp_path / "m.npz", dirichlet, GRID, {}))
    table = np.loadtxt(export_csv(model, tmp_path / "m.csv"), delimiter=",", skiprows=1)
    assert (tmp_path / "m.csv").read_text().splitlines()[0] == "x,y,n," + ",".join(f"p{i}" for i in range(8))
    cx, cy = GRID.cell_centres()
    np.testing.assert_allclose(table[:, :2], np.column_stack([cx.ravel(), cy.ravel()]), atol=1e-3)
    np.testing.assert_array_equal(table[:, 2], np.asarray(dirichlet.counts).sum(-1).ravel())
    np.testing.assert_allclose(table[:, 3:], model.probabilities.reshape(-1, 8), atol=1e-6)
    for resolution in (0.001, 0.003, 0.05):
        fine = Grid((0.0, 6e5), resolution, (2, 3))  # millimetre cells, far out: every centre still its own
        model = load_model(save_model(tmp_path / "f.npz", dirichlet, fine, {}))
        table = np.loadtxt(export_csv(model, tmp_path / "f.csv"), delimiter=",", skiprows=1)
        cx, cy = fine.cell_centres()
        np.testing.assert_allclose(
            table[:, :2], np.column_stack([cx.ravel(), cy.ravel()]), rtol=0, atol=resolution / 200
        )


def test_files_that_are_not_zip_archives_are_named_for_what_they_are(tmp_path):
    (tmp_path / "text.npz").write_text("hello, not a zip")
    np.save(tmp_path / "array.npy", np.ones(3))
    (tmp_path / "empty.npz").write_bytes(b"")
    for name, message in (
        ("text.npz", r"not a zip archive \(it starts with b'hello,'\)"),
        ("array.npy", r"a single NumPy array \(\.npy\)"),
        ("empty.npz", "the file is empty"),
    ):
        with pytest.raises(ValueError, match=rf"{name.replace('.', '[.]')}: not a model file \(\.npz\): {message}"):
            load_model(tmp_path / name)


def test_save_refuses_counts_a_file_could_not_read_back(tmp_path):
    weighted = DirichletMap.create(np.full((2, 3, 8), 1 / 8)).update(np.full((2, 3, 8), 0.5, np.float32))
    with pytest.raises(ValueError, match="save_model: counts: must be whole numbers of observations"):
        save_model(tmp_path / "w.npz", weighted, GRID, {})
    assert not list(tmp_path.iterdir())


def _npy(array) -> bytes:
    import io

    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=True)
    return buffer.getvalue()


def test_archives_that_lie_or_repeat_are_refused_before_anything_is_allocated(dirichlet, tmp_path):
    import io
    import warnings
    import zipfile

    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f4", "fortran_order": False, "shape": (20000, 20000, 200)})
    members = {
        "huge": [("prior.npy", header.getvalue())],
        "twice": [("prior.npy", _npy(np.ones(3))), ("prior.npy", _npy(np.ones(3)))],
        "pickle": [("prior.npy", _npy(np.array([{"a": 1}], dtype=object)))],
        "raw": [("prior.npy", b"raw bytes")],
        "folder": [("prior.npy/", b"")],
    }
    messages = {
        "huge": r"member 'prior.npy' declares a \(20000, 20000, 200\) float32 array of 320 GB",
        "twice": "holds 'prior.npy' more than once",
        "pickle": "holds Python objects",
        "raw": "not a model file",
        "folder": "member 'prior.npy/' is not a .npy array",
    }
    for name, files in members.items():
        path = tmp_path / f"{name}.npz"
        with zipfile.ZipFile(path, "w") as z, warnings.catch_warnings():
            warnings.simplefilter("ignore")  # zipfile warns of the duplicate name
            for member, data in files:
                z.writestr(member, data)
        with pytest.raises(ValueError, match=messages[name]) as err:
            load_model(path)
        assert str(err.value).startswith(str(path)), name


def test_provenance_nested_too_deep_is_a_clear_error(dirichlet, tmp_path):
    path = save_model(tmp_path / "m.npz", dirichlet, GRID, {"made": "here"})
    fields = dict(np.load(path))
    fields["provenance"] = np.array("[" * 100_000 + "]" * 100_000)
    deep = tmp_path / "deep.npz"
    np.savez(deep, **fields)
    with pytest.raises(ValueError, match="field 'provenance' is JSON nested too deep"):
        load_model(deep)


@pytest.mark.parametrize("bad", [-1.0, 2.5, np.nan, 2.0**31])
def test_people_per_cell_must_be_whole_counts(dirichlet, tmp_path, bad):
    seen = np.minimum(np.asarray(dirichlet.counts).sum(-1), 1).astype(np.float64)
    people = seen.copy()
    people[0, 1] = bad
    with pytest.raises(ValueError, match=r"save_model: cell_people \(people seen per cell\): must be"):
        save_model(tmp_path / "m.npz", dirichlet, GRID, {}, cells={"people": people})
    written = _written_past_save(tmp_path, dirichlet, cell_people=people)
    with pytest.raises(ValueError, match=r"m.npz: cell_people \(people seen per cell\): must be"):
        load_model(written)
    fine = save_model(tmp_path / "ok.npz", dirichlet, GRID, {}, cells={"people": seen})
    assert load_model(fine).cells["people"].dtype == np.int32


def _written_past_save(tmp_path, dirichlet, **cells):
    """A model file with the given cell arrays, written with NumPy so that save_model's checks are not run."""
    fields = dict(np.load(save_model(tmp_path / "base.npz", dirichlet, GRID, {})))
    np.savez(tmp_path / "m.npz", **fields, **cells)
    return tmp_path / "m.npz"


def test_no_cell_counts_more_people_than_observations(dirichlet, tmp_path):
    people = np.asarray(dirichlet.counts).sum(-1)
    people[1, 2] += 1
    message = r"cell_people: 1 cells count more people than observations, the first \(1, 2\)"
    with pytest.raises(ValueError, match="save_model: " + message):
        save_model(tmp_path / "m.npz", dirichlet, GRID, {}, cells={"people": people})
    with pytest.raises(ValueError, match="m.npz: " + message):
        load_model(_written_past_save(tmp_path, dirichlet, cell_people=people))
    prior_only = DirichletMap.create(dirichlet.prior, 5.0)
    with pytest.raises(ValueError, match="cells count more people than observations"):
        save_model(tmp_path / "m.npz", prior_only, GRID, {}, cells={"people": np.ones(GRID.shape)})


@pytest.mark.parametrize(
    "cells, message",
    [
        ({"notes": np.full((2, 3), "x", object)}, "cell array 'notes': must hold real numbers or bools, got object"),
        ({"notes": np.full((2, 3), "x")}, "cell array 'notes': must hold real numbers or bools, got <U1"),
        ({"z": np.ones((2, 3)) * 1j}, "cell array 'z': must hold real numbers"),
        ({"a b": np.ones((2, 3))}, "cell array name 'a b'"),
        ({"computed": np.ones((2, 3))}, "cell array 'computed' must be bool"),
    ],
)
def test_save_model_refuses_cell_arrays_no_reader_takes(dirichlet, tmp_path, cells, message):
    with pytest.raises(ValueError, match=f"save_model: {message}"):
        save_model(tmp_path / "m.npz", dirichlet, GRID, {}, cells=cells)
    assert not (tmp_path / "m.npz").exists()


def test_a_complex_origin_is_refused(dirichlet, tmp_path):
    path = save_model(tmp_path / "m.npz", dirichlet, GRID, {})
    fields = dict(np.load(path))
    fields["origin"] = fields["origin"] + 5j
    np.savez(tmp_path / "complex.npz", **fields)
    with pytest.raises(ValueError, match="origin: must be real numbers, got complex128"):
        load_model(tmp_path / "complex.npz")


def test_save_model_writes_nothing_load_model_would_refuse(dirichlet, tmp_path):
    nan_alpha = DirichletMap(dirichlet.prior, np.float32("nan"), dirichlet.counts)  # past create's checks
    for args, match in (
        ((tmp_path / "a.npz", nan_alpha, GRID, {}), "alpha"),
        ((tmp_path / "b.npz", dirichlet, GRID, {"x": float("nan")}), "read back"),
        ((tmp_path / "c.npz", dirichlet, GRID, ["not", "a", "dict"]), "provenance: a JSON object"),
        ((tmp_path / "d.npz", dirichlet, GRID, {"s": {1, 2}}), "read back"),
        ((tmp_path, dirichlet, GRID, {}), "is a folder"),
        ((tmp_path / "e.npz", None, GRID, {}), "a DirichletMap and a Grid"),
    ):
        with pytest.raises(ValueError, match=match):
            save_model(*args)
    assert not list(tmp_path.glob("*.npz"))
    with pytest.raises(ValueError, match="load_model: path: a file name"):
        load_model(None)


def test_the_cell_arrays_the_commands_read_are_one_value_per_cell(tmp_path):
    grid = Grid((0.0, 0.0), 1.0, (2, 3))
    d = DirichletMap.create(np.full((2, 3, 8), 1 / 8), 5.0)
    for cells, match in (
        ({"computed": np.ones((2, 3, 3), bool)}, "'computed' .* does not fit"),
        ({"people": np.ones((2, 3, 2), np.int32)}, "'people' .* does not fit"),
    ):
        with pytest.raises(ValueError, match=match):
            save_model(tmp_path / "m.npz", d, grid, {}, cells)
    save_model(tmp_path / "m.npz", d, grid, {}, {"computed": np.ones((2, 3), bool)})
    fields = dict(np.load(tmp_path / "m.npz"))
    fields["cell_computed"] = np.ones((2, 3, 3), bool)
    np.savez(tmp_path / "bad.npz", **fields)
    with pytest.raises(ValueError, match=r"bad\.npz: cell array 'computed' of shape \(2, 3, 3\)"):
        load_model(tmp_path / "bad.npz")
