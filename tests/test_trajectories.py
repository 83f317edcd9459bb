"""Per-person steps: angles, speeds and sampling intervals against plain loops."""

import numpy as np
import pytest

from bff_jax import motion_angles_from_positions, speeds_from_positions
from bff_jax.trajectories import median_interval


def test_motion_angles_from_positions():
    pid = np.array([2, 1, 2, 1, 1, 3, 2])
    time = np.array([0.0, 0.0, 1.0, 1.0, 2.0, 0.0, 2.0])
    x = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 5.0, 1.0])
    y = np.array([0.0, 0.0, 1.0, 1.0, 1.0, 5.0, 2.0])
    a = motion_angles_from_positions(pid, time, x, y)
    expected = [np.pi / 4, np.pi / 2, np.pi / 2, np.nan, np.nan, np.nan, np.pi / 2]
    np.testing.assert_allclose(a, expected)


def test_motion_angles_loop_agreement(rng):
    n = 200
    pid = rng.integers(0, 10, n)
    time = rng.permutation(n).astype(float)
    x = rng.normal(size=n)
    y = rng.normal(size=n)
    a = motion_angles_from_positions(pid, time, x, y)
    for p in np.unique(pid):
        idx = np.flatnonzero(pid == p)
        idx = idx[np.argsort(time[idx])]
        for j, i in enumerate(idx):
            if len(idx) == 1:
                assert np.isnan(a[i])
                continue
            nxt, prv = (idx[j + 1], i) if j + 1 < len(idx) else (i, idx[j - 1])
            assert a[i] == pytest.approx(np.arctan2(y[nxt] - y[prv], x[nxt] - x[prv]))


def test_speeds_loop_agreement(rng):
    n = 150
    pid = rng.integers(0, 8, n)
    time = rng.permutation(n).astype(float) * 0.5
    x, y = rng.normal(size=n), rng.normal(size=n)
    s = speeds_from_positions(pid, time, x, y)
    for p in np.unique(pid):
        idx = np.flatnonzero(pid == p)
        idx = idx[np.argsort(time[idx])]
        for j, i in enumerate(idx):
            if len(idx) == 1:
                assert np.isnan(s[i])
                continue
            a, b = (idx[j], idx[j + 1]) if j + 1 < len(idx) else (idx[j - 1], idx[j])
            assert s[i] == pytest.approx(np.hypot(x[b] - x[a], y[b] - y[a]) / (time[b] - time[a]))


def test_median_interval():
    pid = np.array([1, 1, 1, 2, 2, 3])
    frame = np.array([0, 6, 12, 3, 9, 100])
    assert median_interval(pid, frame) == 6.0
    assert median_interval(np.array([1]), np.array([5.0])) == 1.0


def test_bad_shapes():
    with pytest.raises(ValueError, match="equal length"):
        motion_angles_from_positions(np.zeros(3), np.zeros(3), np.zeros(2), np.zeros(3))
