"""The embedded default data, in the published BFF layout."""

import numpy as np
import pytest

from bff_jax import transition_counts
from bff_jax.io import datasets

DATA = datasets.default_data_dir()


@pytest.fixture(scope="module")
def info():
    meta = datasets.scenes_info(DATA)
    assert meta is not None, "the package ships simulated scenes with scenes.json"
    return meta


def test_layout_and_sizes(info):
    atc = datasets.load_atc_map(DATA)
    kth = datasets.load_kth_map(DATA)
    assert atc.resolution == kth.resolution == 0.05
    assert 50 <= atc.grid.extent[1] - atc.grid.extent[0] <= 80
    test_day = datasets.load_atc_day(DATA, datasets.ATC_TEST_DAY)
    library = datasets.load_kth_tracks(DATA)
    assert len(test_day) >= 150_000 and len(library) >= 150_000
    train_day = datasets.load_atc_day(DATA, datasets.ATC_TRAIN_DAY)
    grid = datasets.floor_field_grid(atc, datasets.ATC_GRID_ORIGIN)
    counts = np.asarray(transition_counts(grid, train_day.x, train_day.y, train_day.motion_angle))
    assert (counts.sum(-1) > 0).sum() >= 1000
    # The scenes record every row they wrote; the reader drops standing ones (below DEFAULT_MIN_SPEED) and counts them.
    assert (
        info["environments"]["mall"]["days"][datasets.ATC_TRAIN_DAY]["observations"]
        == len(train_day) + train_day.n_slow
    )
    shipped = sum(p.stat().st_size for p in DATA.rglob("*") if p.is_file())
    assert shipped < 15e6


def test_missing_file_names_the_file_and_layout(tmp_path):
    (tmp_path / "ATC").mkdir()
    with pytest.raises(ValueError, match=r"localization_grid.yaml.*expected layout"):
        datasets.load_atc_map(tmp_path)
    with pytest.raises(ValueError, match=r"atc-20121118_5.csv"):
        datasets.load_atc_day(tmp_path, "20121118")
    with pytest.raises(ValueError, match=r"kth_trajectory_data.csv"):
        datasets.load_kth_tracks(tmp_path)
    assert datasets.scenes_info(tmp_path) is None
