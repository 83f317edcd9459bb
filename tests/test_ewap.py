"""The ETH walking-pedestrian reader and experiment, on the real files in ../shared/data/ewap."""

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import ON_CI

from bff_jax.io import ewap

EWAP = Path(os.environ.get("BFF_EWAP_DIR", Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ewap"))
FOUND = (EWAP / "seq_eth" / "obsmat.txt").is_file()
# Skipped without the data, except on CI, which has ../shared: there the tests run and fail.
needs_data = pytest.mark.skipif(not FOUND and not ON_CI, reason=f"EWAP data not found at {EWAP} (set BFF_EWAP_DIR)")


def test_the_data_is_there_on_ci():
    assert FOUND or not ON_CI, f"CI=true but the EWAP data is not at {EWAP}"


@pytest.fixture(scope="module")
def scenes():
    return {name: ewap.load_scene(EWAP, f"seq_{name}") for name in ("eth", "hotel")}


@needs_data
@pytest.mark.parametrize("name, n_obs, n_people", [("eth", 8908, 360), ("hotel", 6544, 390)])
def test_counts(scenes, name, n_obs, n_people):
    t = scenes[name].tracks
    assert len(t) == n_obs and np.unique(t.person_id).size == n_people
    m = ewap.moving(t)
    assert len(m) + m.n_dropped == n_obs and np.all(np.isfinite(m.motion_angle))


@needs_data
@pytest.mark.parametrize("name", ["eth", "hotel"])
def test_observations_inside_map(scenes, name):
    scene = scenes[name]
    x0, x1, y0, y1 = scene.occupancy.grid.extent
    t = scene.tracks
    assert (t.x >= x0).all() and (t.x < x1).all() and (t.y >= y0).all() and (t.y < y1).all()
    assert scene.occupancy.resolution == 0.05
    row, col = scene.occupancy.image_pixel(t.x, t.y)
    values = scene.occupancy.values[scene.occupancy.grid.shape[0] - 1 - row, col]
    assert (values == 0).mean() > 0.99  # a few annotated points touch drawn obstacles


@needs_data
@pytest.mark.parametrize("name", ["eth", "hotel"])
def test_angles_agree_with_stored_velocities(scenes, name):
    raw = np.loadtxt(EWAP / f"seq_{name}" / "obsmat.txt")
    t = scenes[name].tracks
    speed = np.hypot(raw[:, 5], raw[:, 7])
    fast = speed > 0.5
    diff = np.angle(np.exp(1j * (t.motion_angle[fast] - np.arctan2(raw[fast, 7], raw[fast, 5]))))
    assert np.median(np.abs(diff)) < 0.1 and np.mean(np.abs(diff) < 0.5) > 0.95


@pytest.mark.slow
@needs_data
def test_quick_experiment(tmp_path, capsys):
    from experiments.transfer_eth import main as transfer_eth

    (tmp_path / "none").mkdir()  # a folder without priors: the mall rows are skipped, with a line saying so
    records = transfer_eth.main(
        ["--preset", "test", "--set", f"data_dir={EWAP}", "--out", str(tmp_path), "--set", "resolutions=1.0"]
        + ["--no-progress", "--set", f"priors={tmp_path / 'none'}"]
    )
    assert "no mall priors found" in capsys.readouterr().out and set(records) == {"eth"}
    record = records["eth"]
    assert record["L"]["BFF(uniform)"][0] == 0.125 and record["n"][-1] == record["n_fit"]
    assert record["L"]["FF"][-1] == pytest.approx(record["upper_bound"], rel=1e-6)
    assert record["n"][1] == 200
    for name in ("maps/eth.yaml", "maps/hotel.pgm", "scene_eth.png", "fig3.png", "fig4_eth.png", "table1.md"):
        assert (tmp_path / name).stat().st_size > 0, name


@needs_data
def test_bad_folders_and_files(tmp_path):
    with pytest.raises(ValueError, match="no such EWAP scene folder"):
        ewap.scene_dir(tmp_path, "seq_eth")
    scene = tmp_path / "seq_eth"
    shutil.copytree(EWAP / "seq_eth", scene)
    (scene / "H.txt").unlink()
    with pytest.raises(ValueError, match=r"missing H\.txt"):
        ewap.load_scene(tmp_path, "seq_eth")
    (scene / "H.txt").write_text("1 2 3\n2 4 6\n0 0 1\n")
    with pytest.raises(ValueError, match="singular"):
        ewap.load_scene(tmp_path, "seq_eth")
    lines = (scene / "obsmat.txt").read_text().splitlines()
    lines[4] = "780 1 8.4 0 3.5 1.6 0"
    (scene / "obsmat.txt").write_text("\n".join(lines))
    with pytest.raises(ValueError, match="line 5: expected 8 numbers, found 7"):
        ewap.read_obsmat(scene / "obsmat.txt")
    lines[4] = "780 1 8.4 0 x 1.6 0 0.1"
    (scene / "obsmat.txt").write_text("\n".join(lines))
    with pytest.raises(ValueError, match="line 5: non-numeric"):
        ewap.read_obsmat(scene / "obsmat.txt")


def test_a_map_resolution_that_is_no_pixel_size_is_named():
    for resolution in (0, -0.05, float("nan"), 100):
        with pytest.raises(ValueError, match=r"resolution: the map.s metres per pixel, 0\.001 to 10"):
            ewap.load_scene(EWAP, "seq_eth", resolution)  # before the folder is read: it need not be there


@needs_data
def test_a_file_mixing_annotation_rates_is_warned_about(tmp_path):
    lines = (EWAP / "seq_eth" / "obsmat.txt").read_text().splitlines()[:60]
    every_frame = [f"{f:.7e} 9.99e+02 1.0e+00 0.0e+00 {0.01 * f:.7e} 0.0e+00 0.0e+00 1.0e-01" for f in range(1, 400)]
    mixed = tmp_path / "obsmat.txt"
    mixed.write_text("\n".join(lines + every_frame) + "\n")
    with pytest.warns(UserWarning, match="the file mixes annotation rates"):
        ewap.read_obsmat(mixed)
