"""The hourly ATC and THÖR folder readers on small files the tests write, and on the shared files when present."""

from pathlib import Path

import numpy as np
import pytest
from helpers import ON_CI

from bff_jax import testing
from bff_jax.io import atc_hourly, thor
from bff_jax.io.maps import write_ros_map
from bff_jax.trajectories import people_seen

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
needs_shared = pytest.mark.skipif(
    not ON_CI and not SHARED.is_dir(), reason="../shared/data (real ATC and THOR files) is not here"
)


def write_rows(path, rows):
    path.write_text("".join(",".join(str(v) for v in row) + "\n" for row in rows))
    return path


def row(t, pid, x, v=1.0, a=0.5):
    return (t, pid, x, 2.0, v, a)


@pytest.fixture
def hourly(tmp_path):
    write_ros_map(testing.t_junction_map(), tmp_path / "localization_grid.yaml")
    (tmp_path / "hourly").mkdir()
    h = tmp_path / "hourly"
    # Person 7 interleaved with person 3 and out of time order; person 3 appears first.
    write_rows(h / "atc-1024-9_train.csv", [row(1, 3, 1.0), row(5, 7, 2.0), row(2, 3, 1.5), row(4, 7, 2.5)])
    write_rows(h / "atc-1024-9_test.csv", [row(1, 8, 3.0), row(2, 8, 3.1, v=0.0)])
    write_rows(h / "atc-1024-10_test.csv", [row(9, 9, 4.0)])
    (h / "notes.txt").write_text("not a track file")
    return tmp_path


def test_parse_and_format_hours():
    assert atc_hourly.parse_hours("9-14") == (9, 10, 11, 12, 13, 14)
    assert atc_hourly.parse_hours(" 15, 9-10 ,15") == (9, 10, 15)
    assert atc_hourly.format_hours((9, 10, 11, 13, 15, 16)) == "9-11,13,15-16"
    assert atc_hourly.format_hours(atc_hourly.parse_hours("20")) == "20"
    for bad in ("", "9-", "nine", "14-9", "24", "9-25", "1.5"):
        with pytest.raises(ValueError, match="hours"):
            atc_hourly.parse_hours(bad)


def test_load_hours_orders_by_person_then_time_and_names_missing_files(hourly):
    got = atc_hourly.load_hours(hourly, (9, 10), ("train", "test"))
    assert got.files == ("atc-1024-9_train.csv", "atc-1024-9_test.csv", "atc-1024-10_test.csv")
    assert got.missing == ("10_train",)
    t = got.tracks
    assert t.person_id.tolist() == [3, 3, 7, 7, 8, 9] and t.time.tolist() == [1, 2, 4, 5, 1, 9]
    assert t.x.tolist() == [1.0, 1.5, 2.5, 2.0, 3.0, 4.0] and t.n_slow == 1
    assert atc_hourly.load_hours(hourly, (9,), ("test",), min_speed=0).tracks.person_id.tolist() == [8, 8]


def test_a_walk_across_the_full_hour_is_one_trajectory(hourly):
    write_rows(hourly / "hourly" / "atc-1024-10_train.csv", [row(3599, 3, 5.0), row(3600, 11, 6.0)])
    got = atc_hourly.load_hours(hourly, "9-10")
    assert got.tracks.person_id.tolist() == [3, 3, 3, 7, 7, 8, 11, 9]
    assert got.tracks.time.tolist() == [1, 2, 3599, 4, 5, 1, 3600, 9]
    assert atc_hourly.parse_hours_of((10, 9, 10)) == (9, 10)
    for bad in ((), (24,), (9.5,), "nine", None, 9):
        with pytest.raises(ValueError, match="hours"):
            atc_hourly.load_hours(hourly, bad)


def test_hourly_errors_name_the_folder(hourly, tmp_path_factory):
    with pytest.raises(
        ValueError, match=r"no file for hours 11-12 \(train/test\); it holds train/test files for hours 9-10"
    ):
        atc_hourly.load_hours(hourly, (11, 12))
    with pytest.raises(ValueError, match=r"no file for hours 10 \(train\); it holds train files for hours 9$"):
        atc_hourly.load_hours(hourly, (10,), ("train",))
    with pytest.raises(ValueError, match="is a file, not a folder"):
        atc_hourly.load_map(hourly / "localization_grid.yaml")
    with pytest.raises(ValueError, match="parts"):
        atc_hourly.load_hours(hourly, (9,), ("val",))
    empty = tmp_path_factory.mktemp("empty")
    with pytest.raises(ValueError, match=r"hourly: no such folder; expected layout"):
        atc_hourly.hour_files(empty)
    with pytest.raises(ValueError, match=r"missing file .*localization_grid\.yaml"):
        atc_hourly.load_map(empty)
    (empty / "hourly").mkdir()
    with pytest.raises(ValueError, match="no atc-<mmdd>-<h>"):
        atc_hourly.hour_files(empty)
    write_rows(hourly / "hourly" / "atc-1118-11_test.csv", [row(1, 1, 1.0)])
    with pytest.raises(ValueError, match="several days"):
        atc_hourly.hour_files(hourly)
    write_rows(hourly / "hourly" / "atc-1024-20_test.csv", [(1, 2, 3)])
    (hourly / "hourly" / "atc-1118-11_test.csv").unlink()
    with pytest.raises(ValueError, match=r"atc-1024-20_test.csv.*line 1"):
        atc_hourly.load_hours(hourly, (20,))


def test_people_seen_against_a_loop():
    rng = np.random.default_rng(0)
    ids = rng.integers(0, 12, 200)
    sizes = np.array([0, 1, 5, 50, 199, 200])
    want = [len(set(ids[:n].tolist())) for n in sizes]
    got = people_seen(ids, sizes)
    assert got.tolist() == want and got.dtype == np.int64 and got.shape == sizes.shape
    with pytest.raises(ValueError, match="sizes"):
        people_seen(ids, [201])
    with pytest.raises(ValueError, match="1-D"):
        people_seen(ids.reshape(20, 10), [1])


def test_load_room_runs_in_time_order_with_distinct_people(tmp_path):
    write_ros_map(testing.t_junction_map(), tmp_path / "room.yaml")
    write_rows(tmp_path / "run-1.csv", [row(2, 1, 1.0), row(0, 2, 2.0), row(1, 1, 1.5), row(3, 2, 0.0, v=0, a=0)])
    write_rows(tmp_path / "run-2.csv", [row(1, 1, 3.0), row(0, 5, 4.0)])
    room = thor.load_room(tmp_path)
    assert room.name == "room" and room.files == ("run-1.csv", "run-2.csv")
    assert room.tracks.time.tolist() == [0, 1, 2, 0, 1] and room.tracks.n_slow == 1
    assert room.tracks.person_id.tolist() == [1, 0, 0, 6, 2]


def test_room_errors_name_the_folder(tmp_path):
    with pytest.raises(ValueError, match="no such folder"):
        thor.load_room(tmp_path / "nope")
    with pytest.raises(ValueError, match="expected one map YAML, found none"):
        thor.load_room(tmp_path)
    write_ros_map(testing.t_junction_map(), tmp_path / "a.yaml")
    with pytest.raises(ValueError, match="no CSV runs"):
        thor.load_room(tmp_path)
    write_ros_map(testing.t_junction_map(), tmp_path / "b.yaml")
    with pytest.raises(ValueError, match=r"found a\.yaml, b\.yaml"):
        thor.load_room(tmp_path)


@needs_shared
def test_the_shared_atc_day_reads_as_its_readme_says():
    folder = SHARED / "atc-20121024"
    files = atc_hourly.hour_files(folder)
    assert len(files) == 23 and (12, "train") not in files
    day = atc_hourly.load_hours(folder, range(9, 21), min_speed=0)
    assert len(day.tracks) == 624_951 and np.unique(day.tracks.person_id).size == 15_066
    assert day.missing == ("12_train",)
    hour_15 = atc_hourly.load_hours(folder, (15,), min_speed=0)
    assert len(hour_15.tracks) == 75_627
    assert np.all(np.diff(hour_15.tracks.time[hour_15.tracks.person_id == hour_15.tracks.person_id[0]]) > 0)
    occupancy = atc_hourly.load_map(folder)
    assert occupancy.values.shape == (1200, 2800) and occupancy.grid.resolution == pytest.approx(0.05)


@needs_shared
def test_the_shared_thor_room_reads_as_its_readme_says():
    room = thor.load_room(SHARED / "thor", min_speed=0)
    assert room.name == "thor3" and len(room.tracks) == 2721 and np.unique(room.tracks.person_id).size == 126
    assert np.all(np.diff(room.tracks.time) >= 0)
    assert room.occupancy.values.shape == (2350, 2300) and room.occupancy.grid.resolution == pytest.approx(0.01)


def test_free_cells_against_a_loop(tmp_path):
    from experiments.common import scenes, settings
    from experiments.transfer_thor import run as transfer_thor

    write_ros_map(testing.t_junction_map(), tmp_path / "room.yaml")
    write_rows(tmp_path / "run.csv", [row(0, 1, 1.0), row(1, 1, 1.5)])
    env = scenes.thor_environment(thor.load_room(tmp_path), settings.preset("quick"))
    free = transfer_thor.free_cells(env)
    assert free.shape == env.grid.shape and free.dtype == bool and 0 < free.sum() < free.size
    occ, (ox, oy), res = env.occupancy, env.occupancy.origin, env.occupancy.resolution
    cx, cy = env.grid.cell_centres()
    for r in range(free.shape[0]):
        for c in range(free.shape[1]):
            i, j = int((cy[r, c] - oy) // res), int((cx[r, c] - ox) // res)
            inside = 0 <= i < occ.values.shape[0] and 0 <= j < occ.values.shape[1]
            assert free[r, c] == (inside and occ.values[i, j] == 0), (r, c)
