"""Tempering a prior toward uniform, and the weight fitted on other buildings."""

import numpy as np
import pytest
from helpers import loop_counts, random_points, random_prior

from bff_jax import Grid
from bff_jax.calibration import (
    BLEND_GRID,
    CALIBRATION_FILE,
    TEMPER_GRID,
    blend,
    blend_scores,
    check_weight,
    companion_folder,
    fit_blend,
    fit_temper,
    read_calibration,
    temper,
    temper_scores,
    write_calibration,
)
from bff_jax.floor_field import transition_counts


def test_temper_mixes_with_uniform_in_the_priors_dtype():
    rng = np.random.default_rng(0)
    prior = random_prior(rng, (3, 4), 8).astype(np.float32)
    for w in (0.0, 0.3, 1.0):
        got = np.asarray(temper(prior, w))
        assert got.shape == (3, 4, 8) and got.dtype == np.float32
        np.testing.assert_allclose(got, (1 - w) * prior + w / 8, rtol=1e-6)
        np.testing.assert_allclose(got.sum(-1), 1.0, rtol=1e-5)
    for bad in (-0.1, 1.5, True, "0.5", float("nan")):
        with pytest.raises(ValueError, match="weight: the share must be a number in"):
            temper(prior, bad)
    with pytest.raises(ValueError, match="prior: must be"):
        temper(np.ones((2, 8), np.int32), 0.5)
    assert check_weight(np.float32(0.25)) == 0.25


def test_temper_scores_match_a_loop_and_the_fit_takes_the_best_mean():
    rng = np.random.default_rng(1)
    grid = Grid((0.0, 0.0), 1.0, (4, 5))
    prior = random_prior(rng, grid.shape, 8)
    x, y, a = random_points(rng, grid, 300, margin=0.5)
    counts = np.asarray(transition_counts(grid, x, y, a, 8))
    np.testing.assert_array_equal(counts, loop_counts(grid, x, y, a, 8))
    outside = int(300 - counts.sum())
    grid_w = (0.0, 0.5, 1.0)
    got = temper_scores(prior, counts, 300, grid_w)
    for w, score in zip(grid_w, got):
        mixed = (1 - w) * prior + w / 8
        total = sum(np.log(mixed[r, c, b]) * counts[r, c, b] for r, c, b in np.argwhere(counts > 0))
        assert score == pytest.approx((total + outside * np.log(1 / 8)) / 300, rel=1e-5)
    assert got[-1] == pytest.approx(np.log(1 / 8), rel=1e-6)
    rows = [np.array([-2.0, -1.5, -1.8]), np.array([-2.0, -1.9, -1.7])]
    assert fit_temper(rows, grid_w) == 0.5  # means -2.0, -1.7, -1.75
    assert fit_temper([np.array([-np.inf, -2.5, -2.1])], grid_w) == 1.0
    with pytest.raises(ValueError, match="one row of 3 scores per building"):
        fit_temper([np.zeros(4)], grid_w)
    with pytest.raises(ValueError, match="no weight"):
        fit_temper([np.full(3, -np.inf)], grid_w)
    assert TEMPER_GRID[0] == 0.0 and TEMPER_GRID[-1] == 1.0


def test_blend_mixes_three_distributions_and_checks_its_shares():
    rng = np.random.default_rng(2)
    p, q = (random_prior(rng, (2, 3), 8).astype(np.float32) for _ in range(2))
    got = np.asarray(blend(p, q, 0.3, 0.2))
    np.testing.assert_allclose(got, 0.5 * p + 0.3 * q + 0.2 / 8, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(blend(p, q, 0.0, 0.4)), np.asarray(temper(p, 0.4)))
    np.testing.assert_allclose(np.asarray(blend(p, q, 1.0, 0.0)), q, rtol=1e-6)
    with pytest.raises(ValueError, match="together at most 1"):
        blend(p, q, 0.7, 0.5)
    with pytest.raises(ValueError, match="companion: needed"):
        blend(p, None, 0.5)
    with pytest.raises(ValueError, match="companion: must have the prior's shape"):
        blend(p, q[:1], 0.5)
    assert BLEND_GRID.shape == (231, 2) and BLEND_GRID.sum(1).max() == 1.0


def test_blend_scores_and_fit_take_the_best_mean_or_worst_pair():
    rng = np.random.default_rng(3)
    grid = Grid((0.0, 0.0), 1.0, (3, 3))
    p, q = random_prior(rng, grid.shape, 8), random_prior(rng, grid.shape, 8)
    x, y, a = random_points(rng, grid, 200, margin=0.0)
    counts = np.asarray(transition_counts(grid, x, y, a, 8))
    pairs = np.array([(0.0, 0.0), (0.5, 0.25), (1.0, 0.0)])
    got = blend_scores(p, q, counts, 200, pairs)
    want = [temper_scores(np.asarray(blend(p, q, c, w)), counts, 200, (0.0,))[0] for c, w in pairs]
    np.testing.assert_allclose(got, want, rtol=1e-6)
    rows = [np.array([-2.0, -1.5, -1.8]), np.array([-2.0, -1.9, -1.7])]
    assert fit_blend(rows, pairs) == (0.5, 0.25)
    assert fit_blend(rows, pairs, objective="worst") == (1.0, 0.0)  # lowest -2.0, -1.9, -1.8
    assert fit_temper(rows, (0.0, 0.5, 1.0), objective="worst") == 1.0
    with pytest.raises(ValueError, match="objective: one of mean, worst, got 'median'"):
        fit_blend(rows, pairs, objective="median")


def test_a_calibration_file_round_trips_and_bad_ones_are_named(tmp_path):
    companion = {"network": "pretrained:corpus", "resolution": 0.8, "share": 0.4}
    path = write_calibration(tmp_path / "checkpoints", 0.1, {"by": "a test"}, companion)
    assert path == tmp_path / CALIBRATION_FILE
    record = read_calibration(tmp_path)
    assert record == {"temper": 0.1, "fitted": {"by": "a test"}, "blend": companion}
    assert read_calibration(tmp_path / "elsewhere") == {}
    with pytest.raises(ValueError, match="add up to more than 1"):
        write_calibration(tmp_path, 0.7, {}, companion)
    for bad in ('{"fitted": {}}', '{"temper": 2}', "[]", '{"temper": 0.1, "blend": {"network": "x", "share": 0.5}}'):
        path.write_text(bad)
        with pytest.raises(ValueError, match="not a calibration record"):
            read_calibration(tmp_path)
    path.write_text('{"temper": 0.5, "blend": {"network": "x", "resolution": 0.8, "share": 0.6}}')
    with pytest.raises(ValueError, match="add up to more than 1"):
        read_calibration(tmp_path)
    path.write_text('{"temper": 0.1, "temper": 0.9}')  # a hand edit that leaves the old weight in
    with pytest.raises(ValueError, match="the key 'temper' is given twice"):
        read_calibration(tmp_path)
    assert companion_folder(tmp_path, {"network": "other/priors/0.8"}) == tmp_path / "other/priors/0.8"
