"""The simulated scenes end to end (needs the scenes extra: shapely and jupedsim)."""

import numpy as np
import pytest
from helpers import ON_CI

if ON_CI:  # CI installs the scenes extra: missing, it is a failure, not a skip
    import jupedsim  # noqa: F401
    import shapely
else:
    shapely = pytest.importorskip("shapely", reason="scenes extra not installed (make scenes-deps)")
    pytest.importorskip("jupedsim", reason="jupedsim not installed: run `make scenes-deps` (CI does)")

from shapely.geometry import Point

from bff_jax import read_kth_csv
from bff_jax.io import datasets
from bff_jax.scenes import build, plans
from experiments.make_scenes import main as make_scenes

pytestmark = pytest.mark.slow

SCALE = 0.03


def in_free_space(plan, x, y):
    """(n,) bool: positions inside the plan's walkable area."""
    shapely.prepare(plan.walkable)
    return shapely.contains_xy(plan.walkable, np.asarray(x), np.asarray(y))


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("scenes")
    argv = ["--preset", "test", "--set", f"data_dir={out}", "--set", f"scale={SCALE}", "--workdir", str(out / "fig")]
    info = make_scenes.main([*argv, "--no-progress"])
    return out, info


@pytest.mark.parametrize("plan", [plans.mall_plan(), plans.library_plan()], ids=["mall", "library"])
def test_plans_are_consistent(plan):
    for name, xy in {**plan.shops, **plan.browse}.items():
        assert plan.walkable.contains(Point(xy).buffer(0.3)), name
    for name, poly in plan.entrances.items():
        assert plan.walkable.contains(poly), name
    occ = plans.rasterize(plan)
    assert occ.resolution == 0.05
    x, y = occ.grid.cell_centres()
    free = ~occ.occupied
    assert free.sum() * 0.05**2 == pytest.approx(plan.area_m2, rel=0.01)
    assert in_free_space(plan, x[free][::97], y[free][::97]).all()


def test_maps_and_tracks_load_and_stay_in_free_space(written):
    out, info = written
    for occupancy, tracks in [
        (datasets.load_atc_map(out), datasets.load_atc_day(out, datasets.ATC_TRAIN_DAY)),
        (datasets.load_atc_map(out), datasets.load_atc_day(out, datasets.ATC_TEST_DAY)),
        (datasets.load_kth_map(out), datasets.load_kth_tracks(out)),
    ]:
        assert len(tracks) > 500
        row, col = occupancy.image_pixel(tracks.x, tracks.y)
        rows = occupancy.grid.shape[0]
        assert (occupancy.values[rows - 1 - row, col] == 0).mean() > 0.999
    assert set(info["environments"]) == {"mall", "library"}
    assert (out / "fig" / "mall.png").stat().st_size > 10_000


def test_angles_match_positions(written):
    out, _ = written
    t = read_kth_csv(datasets.kth_tracks_path(out), min_speed=0)  # every row: consecutive samples of each person
    order = np.lexsort((t.time, t.person_id))
    pid, x, y, a = t.person_id[order], t.x[order], t.y[order], t.motion_angle[order]
    same = pid[1:] == pid[:-1]
    moved = same & (np.hypot(np.diff(x), np.diff(y)) > 0.05)
    step = np.arctan2(np.diff(y), np.diff(x))
    diff = np.angle(np.exp(1j * (a[:-1] - step)))[moved]
    # The file stores angles to 9 decimals and positions to the micrometre; the steps are the simulation's.
    assert np.abs(diff).max() < 0.05
    assert np.nanmedian(t.velocity) == pytest.approx(1.2, abs=0.3)


def test_same_seed_same_files(written, tmp_path):
    out, _ = written
    again = tmp_path / "again"
    build.write_scenes(again, seed=0, scale=SCALE, progress=False)
    for rel in [
        "ATC/localization_grid.pgm",
        f"ATC/subsampled/atc-{datasets.ATC_TEST_DAY}_5.csv.gz",
        "KTH_track/kth_trajectory_data.csv.gz",
        "scenes.json",
    ]:
        assert (again / rel).read_bytes() == (out / rel).read_bytes(), rel
