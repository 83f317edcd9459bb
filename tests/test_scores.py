import math

import numpy as np
import pytest
from helpers import loop_bin, loop_cell, random_points

from bff_jax import Grid, floor_field, transition_counts
from bff_jax.errors import InputError
from bff_jax.scores import brier_score, log_score, score_report, scores_from_counts

GRID = Grid((0.0, 0.0), 1.0, (5, 7))


def loop_scores(model, grid, x, y, a, missing):
    """(L, log, Brier, zero-probability count), one observation at a time."""
    k = model.shape[-1]
    like, log, brier, n, zero = 0.0, 0.0, 0.0, 0, 0
    for xi, yi, ai in zip(x, y, a, strict=True):
        cell = loop_cell(grid, xi, yi)
        if cell is None or model[cell].sum() == 0:
            if missing == "skip":
                continue
            d = np.full(k, 1.0 / k) if missing == "uniform" else np.zeros(k)
        else:
            d = model[cell]
        b = loop_bin(ai, k)
        like += d[b]
        if d[b] > 0:
            log += math.log(d[b])
        else:
            log = -math.inf
            zero += cell is not None and model[cell].sum() > 0
        brier += sum((d[i] - (i == b)) ** 2 for i in range(k))
        n += 1
    return like / n, log / n, brier / n, zero


@pytest.mark.parametrize("k", [4, 8])
@pytest.mark.parametrize("missing", ["uniform", "skip", "zero"])
@pytest.mark.parametrize("smooth", [True, False])
def test_scores_match_a_loop(rng, missing, k, smooth):
    x, y, a = random_points(rng, GRID, 300, margin=1.0)
    fit = random_points(rng, GRID, 80, margin=0.0)
    counts = np.asarray(transition_counts(GRID, *fit, k=k), np.float64)
    model = np.asarray(floor_field(counts + 0.5 if smooth else counts))
    report = score_report(model, GRID, x, y, a, missing=missing)
    like, log, brier, zero = loop_scores(model, GRID, x, y, a, missing)
    assert isinstance(report.log_score, float) and isinstance(report.n_zero, int)
    assert report.likelihood == pytest.approx(like, rel=1e-5)
    assert report.brier == pytest.approx(brier, rel=1e-5)
    assert report.n_zero == zero
    if math.isinf(log):
        assert report.log_score == -math.inf
    else:
        assert report.log_score == pytest.approx(log, rel=1e-5)
    assert report.n_outside + report.n_no_model <= report.n_observations == 300


def test_zero_probability_observations_are_counted_and_make_the_log_score_minus_infinity():
    model = np.zeros((5, 7, 8))
    model[0, 0, 0] = 1.0
    x, y = np.array([0.5, 0.5, 0.5, 3.5]), np.array([0.5, 0.5, 0.5, 3.5])
    angles = np.array([0.0, 0.0, np.pi, 0.0])
    r = score_report(model, GRID, x, y, angles)
    assert (r.n_zero, r.n_no_model, r.n_outside) == (1, 1, 0)
    assert r.log_score == -math.inf
    assert r.brier == pytest.approx((0 + 0 + 2 + (1 - 1 / 8)) / 4)
    assert log_score(model, GRID, x[:2], y[:2], angles[:2]) == 0.0
    assert brier_score(model, GRID, x[:2], y[:2], angles[:2]) == 0.0


def expected_scores(p, d):
    """Expected L, log score and Brier loss of model d when directions come from p."""
    return {
        "L": float(p @ d),
        "log": float(p @ np.log(np.maximum(d, 1e-300))),
        "brier": float(sum(p[b] * np.sum((d - np.eye(8)[b]) ** 2) for b in range(8))),
    }


def test_a_proper_score_prefers_the_truth_and_l_prefers_the_sure_guess(rng):
    for _ in range(20):
        p = rng.dirichlet(np.full(8, 0.7))
        honest, sure = p, np.eye(8)[np.argmax(p)]
        other = rng.dirichlet(np.ones(8))
        truth, one_hot, rival = (expected_scores(p, d) for d in (honest, sure, other))
        assert truth["log"] >= max(one_hot["log"], rival["log"])
        assert truth["brier"] <= min(one_hot["brier"], rival["brier"])
        assert one_hot["L"] >= truth["L"]


def test_scores_from_counts_agree_with_the_tracks_and_check_their_inputs(rng):
    x, y, a = random_points(rng, GRID, 200, margin=1.0)
    model = np.asarray(floor_field(np.ones((5, 7, 8))))
    e = np.asarray(transition_counts(GRID, x, y, a))
    by_counts = scores_from_counts(model, e, 200)
    assert by_counts == score_report(model, GRID, x, y, a)
    assert by_counts.to_dict()["n_observations"] == 200
    with pytest.raises(InputError, match="n_observations"):
        scores_from_counts(model, e, int(e.sum()) - 1)
    with pytest.raises(InputError, match="eval_counts"):
        scores_from_counts(model, e[..., :4], 200)
    with pytest.raises(InputError, match="missing"):
        scores_from_counts(model, e, 200, missing="drop")
    with pytest.raises(InputError, match="model"):
        score_report(model[:2], GRID, x, y, a)
    with pytest.raises(InputError, match="no observations"):
        score_report(model, GRID, x[:0], y[:0], a[:0])


def test_fractional_counts_lists_and_a_prior_that_rules_out_a_seen_bin_are_refused_or_read(rng):
    from bff_jax.alpha import fit_alpha

    model = np.full((5, 7, 8), 1 / 8)
    half = np.zeros((5, 7, 8))
    half[0, 0, 0] = 0.5
    with pytest.raises(InputError, match="whole numbers"):
        scores_from_counts(model, half, 1)
    assert score_report(model, GRID, [0.5], [0.5], [0.1]).likelihood == pytest.approx(1 / 8)
    counts = np.zeros((3, 4))
    counts[:, 1] = 2
    with pytest.raises(InputError, match="prior: 0 in a bin with counts"):
        fit_alpha(np.array([1.0, 0.0, 0.0, 0.0]), counts)
