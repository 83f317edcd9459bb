"""Per-person steps: angles, speeds and sampling intervals against plain loops."""

import numpy as np
import pytest

from bff_jax import motion_angles_from_positions, speeds_from_positions
from bff_jax.trajectories import by_person_order, median_interval, resample_mask, trajectory_ends


def test_motion_angles_from_positions():
    pid = np.array([2, 1, 2, 1, 1, 3, 2])
    time = np.array([0.0, 0.0, 1.0, 1.0, 2.0, 0.0, 2.0])
    x = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 5.0, 1.0])
    y = np.array([0.0, 0.0, 1.0, 1.0, 1.0, 5.0, 2.0])
    a = motion_angles_from_positions(pid, time, x, y)
    expected = [np.pi / 4, np.pi / 2, np.pi / 2, np.nan, np.nan, np.nan, np.pi / 2]
    np.testing.assert_allclose(a, expected)


def loop_steps(pid, time):
    """(observation, step start, step end) for every observation of a person seen more than once, by a plain loop."""
    for p in np.unique(pid):
        idx = np.flatnonzero(pid == p)
        idx = idx[np.argsort(time[idx])]
        for j, i in enumerate(idx):
            if len(idx) == 1:
                yield i, None, None
            else:
                yield (i, idx[j], idx[j + 1]) if j + 1 < len(idx) else (i, idx[j - 1], idx[j])


def random_people(rng, n):
    return rng.integers(0, 10, n), rng.permutation(n).astype(float) * 0.5, rng.normal(size=n), rng.normal(size=n)


def step_angle(x, y, time, start, end):
    return np.arctan2(y[end] - y[start], x[end] - x[start])


def step_speed(x, y, time, start, end):
    return np.hypot(x[end] - x[start], y[end] - y[start]) / (time[end] - time[start])


@pytest.mark.parametrize(
    "vectorized, loop", [(motion_angles_from_positions, step_angle), (speeds_from_positions, step_speed)]
)
def test_loop_agreement(rng, vectorized, loop):
    pid, time, x, y = random_people(rng, 200)
    got = vectorized(pid, time, x, y)
    for i, start, end in loop_steps(pid, time):
        if start is None:
            assert np.isnan(got[i])
        else:
            assert got[i] == pytest.approx(loop(x, y, time, start, end))


def test_median_interval():
    pid = np.array([1, 1, 1, 2, 2, 3])
    frame = np.array([0, 6, 12, 3, 9, 100])
    assert median_interval(pid, frame) == 6.0
    assert median_interval(np.array([1]), np.array([5.0])) == 1.0


def test_bad_shapes():
    with pytest.raises(ValueError, match="equal length"):
        motion_angles_from_positions(np.zeros(3), np.zeros(3), np.zeros(2), np.zeros(3))


def test_by_person_order_and_trajectory_ends_match_loops():
    rng = np.random.default_rng(8)
    pid = rng.integers(0, 9, 80)
    time = rng.permutation(80).astype(float)
    order = by_person_order(pid, time)
    first_seen = []
    for p in pid:
        if p not in first_seen:
            first_seen.append(p)
    expected = [i for p in first_seen for i in sorted(np.flatnonzero(pid == p), key=lambda i: time[i])]
    np.testing.assert_array_equal(order, expected)
    sorted_pid = pid[order]
    ends = trajectory_ends(sorted_pid)
    assert ends.dtype == np.int64 and ends[-1] == 80 and len(ends) == len(first_seen)
    for e in ends[:-1]:
        assert sorted_pid[e] != sorted_pid[e - 1]
    assert trajectory_ends(np.zeros(0)).size == 0


def _loop_resample(person_id, time, rate):
    keep = np.zeros(len(time), bool)
    for p in np.unique(person_id):
        rows = np.flatnonzero(person_id == p)
        rows = rows[np.argsort(time[rows], kind="stable")]
        t0, last = time[rows[0]], None
        for i in rows:
            b = np.floor((time[i] - t0) * rate + 0.25)
            if b != last:
                keep[i], last = True, b
    return keep


def test_resample_mask_keeps_one_row_a_bin_per_person_as_a_loop_does():
    rng = np.random.default_rng(3)
    person = rng.integers(0, 6, 200)
    time = np.round(rng.uniform(0, 30, 200) / 0.2) * 0.2 + rng.normal(0, 0.02, 200)
    for rate in (1.0, 0.5, 2.5):
        np.testing.assert_array_equal(resample_mask(person, time, rate), _loop_resample(person, time, rate))
    at_rate = np.arange(10) + rng.normal(0, 0.05, 10)  # 1 Hz with jitter: every row stays
    assert resample_mask(np.zeros(10, int), at_rate, 1.0).all()
    five_hz = np.arange(51) * 0.2  # 0 to 10 s: the first row, then one a second (0.8 s, 1.8 s, ...)
    kept = np.flatnonzero(resample_mask(np.zeros(51, int), five_hz, 1.0))
    np.testing.assert_array_equal(kept, [0, *range(4, 51, 5)])
    assert resample_mask(np.zeros(0, int), np.zeros(0), 1.0).shape == (0,)
    for bad in (0.0, -1.0, float("inf"), "1"):
        with pytest.raises(ValueError, match="rate_hz: must be a positive number"):
            resample_mask(person, time, bad)
    with pytest.raises(ValueError, match="equal length"):
        resample_mask(person[:3], time, 1.0)
    with pytest.raises(ValueError, match="time: 1 times are not finite"):
        resample_mask(person[:2], np.array([0.0, np.nan]), 1.0)


@pytest.mark.parametrize("function", [motion_angles_from_positions, speeds_from_positions])
def test_rows_of_one_time_give_the_same_steps_in_any_order_and_an_infinite_time_none(function):
    rows = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 5.0]])  # time, x, y of one person
    swapped = rows[[1, 0, 2]]
    forward = function(np.ones(3), rows[:, 0], rows[:, 1], rows[:, 2])
    backward = function(np.ones(3), swapped[:, 0], swapped[:, 1], swapped[:, 2])
    np.testing.assert_array_equal(forward, backward[[1, 0, 2]])
    assert np.isnan(function(np.ones(2), [0.0, np.inf], [0.0, 1.0], [0.0, 0.0])).all()


def test_steps_of_other_lengths_and_no_sizes_are_named_or_empty():
    from bff_jax.trajectories import people_seen, to_observations

    with pytest.raises(ValueError, match=r"to_observations: step and same \(n - 1,\)"):
        to_observations(np.ones(3), np.arange(3), np.ones(2, bool))
    assert people_seen([3, 3, 1], []).shape == (0,)
