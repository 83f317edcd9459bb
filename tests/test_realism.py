"""Resampling to a common rate and the floor field's learning speed, against plain loops."""

import numpy as np
import pytest
from helpers import loop_bin, loop_cell

from bff_jax import Grid
from bff_jax.io.tracks import Tracks
from bff_jax.realism import SLACK, LearningSpeed, resample_index
from bff_jax.realism import learning_speed as speed_of_arrays


def random_tracks(rng, people=12, per_person=30, period=0.2, jitter=0.0, size=6.0):
    rows = []
    for p in rng.permutation(people) + 1:
        t0 = rng.uniform(0, 20)
        n = int(rng.integers(1, per_person))
        t = t0 + np.arange(n) * period + rng.uniform(-jitter, jitter, n) * period
        rows += [(ti, p) for ti in np.sort(t)]
    rows = [rows[i] for i in rng.permutation(len(rows))]
    t = np.array([r[0] for r in rows])
    pid = np.array([r[1] for r in rows], np.int64)
    n = t.size
    return Tracks(t, pid, rng.uniform(0, size, n), rng.uniform(0, size, n), rng.uniform(0, 2, n), rng.uniform(-3, 3, n))


def resample(tracks, period=1.0):
    return tracks[resample_index(tracks.person_id, tracks.time, period)]


def learning_speed(grid, t, level=0.9):
    return speed_of_arrays(grid, t.person_id, t.x, t.y, t.motion_angle, level=level)


def loop_resample(tracks, period):
    kept = []
    for p in np.unique(tracks.person_id):
        idx = [i for i in np.argsort(tracks.time, kind="stable") if tracks.person_id[i] == p]
        t0, last = tracks.time[idx[0]], None
        for i in idx:
            slot = int(np.floor((tracks.time[i] - t0) / period + SLACK))
            if slot != last:
                kept.append(i)
                last = slot
    kept.sort(key=lambda i: (tracks.time[i], i))
    return kept


@pytest.mark.parametrize("period,jitter", [(0.2, 0.0), (0.4, 0.0), (0.35, 0.2), (1.0, 0.03), (2.5, 0.0)])
def test_resample_matches_a_loop(period, jitter):
    rng = np.random.default_rng(int(period * 100))
    tracks = random_tracks(rng, period=period, jitter=jitter)
    out = resample(tracks, 1.0)
    expected = loop_resample(tracks, 1.0)
    np.testing.assert_array_equal(out.time, tracks.time[expected])
    np.testing.assert_array_equal(out.person_id, tracks.person_id[expected])
    np.testing.assert_array_equal(out.x, tracks.x[expected])
    assert out.time.dtype == tracks.time.dtype and np.all(np.diff(out.time) >= 0)


def test_resample_keeps_a_jittered_one_hertz_tracker_and_thins_a_fast_one():
    rng = np.random.default_rng(0)
    one_hz = random_tracks(rng, people=20, per_person=40, period=1.0, jitter=0.03)
    assert len(resample(one_hz)) == len(one_hz)
    fast = random_tracks(rng, people=1, per_person=2, period=0.2)
    t = np.arange(51) * 0.2
    fast = Tracks(t, np.ones(51, np.int64), t, t, np.ones(51), np.zeros(51))
    np.testing.assert_allclose(resample(fast).time, np.arange(11.0))
    with pytest.raises(ValueError, match="period"):
        resample(fast, 0.0)
    with pytest.raises(ValueError, match="equal length"):
        resample_index(fast.person_id[:-1], fast.time)
    far = resample_index([1] * 4, [0.0, 1e13, 2e13, 3e13], period=1e-6)  # 1e19 periods: past int64
    np.testing.assert_array_equal(far, [0, 1, 2, 3])


def loop_likelihood(grid, tracks, n, k=8):
    counts = np.zeros((*grid.shape, k))
    cells = [loop_cell(grid, x, y) for x, y in zip(tracks.x, tracks.y)]
    bins = [loop_bin(a, k) for a in tracks.motion_angle]
    for c, b in list(zip(cells, bins))[:n]:
        if c is not None:
            counts[c][b] += 1
    total = 0.0
    for c, b in zip(cells, bins):
        if c is None or counts[c].sum() == 0:
            total += 1 / k
        else:
            total += counts[c][b] / counts[c].sum()
    return total / len(tracks)


@pytest.mark.parametrize("level", [0.5, 0.9, 1.0])
def test_learning_speed_is_the_first_crossing_of_a_plain_loop(level):
    rng = np.random.default_rng(3)
    tracks = random_tracks(rng, people=15, per_person=25, size=7.0)
    tracks = tracks[np.argsort(tracks.time, kind="stable")]
    grid = Grid((0.0, 0.0), 1.0, (6, 6))  # part of the points lie outside (they count 1/k)
    got = learning_speed(grid, tracks, level=level)
    curve = [loop_likelihood(grid, tracks, n) for n in range(len(tracks) + 1)]
    assert isinstance(got, LearningSpeed)
    assert got.upper_bound == pytest.approx(curve[-1], abs=1e-12)
    first = next(n for n, v in enumerate(curve) if v >= level * curve[-1] - 1e-12)
    # the search scans then bisects: it finds the first crossing wherever L grows in that bracket
    assert curve[got.observations] >= level * curve[-1] - 1e-12
    assert got.observations >= first
    assert got.people == np.unique(tracks.person_id[: got.observations]).size
    assert (got.total_observations, got.total_people) == (len(tracks), 15)


def test_learning_speed_finds_the_exact_crossing_of_a_growing_curve():
    # person p walks east through cell p only: each new person adds a cell the floor field gets right, so L
    # grows with n and the first n reaching the level is known in closed form
    per_person = np.array([5, 1, 7, 3, 2, 9, 4, 6, 8, 5])
    pid = np.repeat(np.arange(1, 11), per_person)
    x = np.repeat(np.arange(10) + 0.5, per_person)
    n = pid.size
    tracks = Tracks(np.arange(n, dtype=float), pid, x, np.full(n, 0.5), np.ones(n), np.zeros(n))
    grid = Grid((0.0, 0.0), 1.0, (1, 10))
    for level in (0.3, 0.6, 0.9):
        got = learning_speed(grid, tracks, level=level)
        covered = [per_person[: np.unique(pid[:m]).size].sum() for m in range(n + 1)]
        curve = [(c + (n - c) / 8) / n for c in covered]
        assert got.upper_bound == 1.0
        assert got.observations == next(m for m, v in enumerate(curve) if v >= level)
        assert got.people == np.unique(pid[: got.observations]).size


def test_learning_speed_rejects_bad_input():
    grid = Grid((0.0, 0.0), 1.0, (2, 2))
    empty = Tracks(np.zeros(0), np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))
    with pytest.raises(ValueError, match="no observations"):
        learning_speed(grid, empty)
    one = Tracks(np.zeros(1), np.ones(1, np.int64), np.ones(1), np.ones(1), np.ones(1), np.zeros(1))
    with pytest.raises(ValueError, match="level"):
        learning_speed(grid, one, level=1.5)
    assert learning_speed(grid, one).observations == 1
