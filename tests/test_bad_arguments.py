"""Public functions given arguments of the wrong kind: a ValueError naming the argument, never a TypeError from deep
inside NumPy or JAX, and never a result of a silently wrong shape."""

import dataclasses
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bff_jax import (
    CliffMap,
    DirichletMap,
    Grid,
    OccupancyMap,
    Tracks,
    bin_centres,
    cliff_from_probabilities,
    cliff_prior,
    count_outside,
    cumulative_counts,
    curves_from_counts,
    direction_bins,
    floor_field,
    heldout_curves,
    hierarchical_posterior,
    iter_curated_csv,
    likelihood_curves,
    motion_angles_from_positions,
    people_sizes,
    percent_of_range,
    period_counts,
    period_index,
    posterior,
    read_curated_csv,
    read_ros_map,
    sample_sizes,
    score_report,
    scores_from_counts,
    speeds_from_positions,
    stream_counts,
    uniform_prior,
    wrapped_normal_bins,
    write_cliff_csv,
    write_curated_csv,
)
from bff_jax._checks import scalar
from bff_jax.alpha import fit_alpha, fit_alpha_heldout, fit_alpha_per_cell
from bff_jax.cliff_maps import bin_leak, location_probabilities
from bff_jax.io import atc_hourly
from bff_jax.prior.windows import window_scale, window_scales
from bff_jax.realism import learning_speed, resample_index

GRID = Grid((0.0, 0.0), 1.0, (2, 2))
POINTS = (np.array([0.5, 1.5]), np.array([0.5, 0.5]), np.array([0.0, 1.0]))
POOL = (*POINTS, np.array([1, 2]), np.array([0.0, 1.0]))


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: uniform_prior(shape=(-1,)), r"shape: expected a tuple of sizes >= 0 .* got \(-1,\)"),
        (lambda: uniform_prior(shape=3), "shape: expected a tuple of sizes >= 0"),
        (lambda: direction_bins(np.array(["a", "b"])), "angles: must be real numbers"),
        (lambda: wrapped_normal_bins(0.0, 0.1, k=0), "k must be a positive integer"),
        (lambda: wrapped_normal_bins(0.0, -1.0), r"variance: must be >= 0 \(rad\^2\)"),
        (lambda: wrapped_normal_bins(np.nan, 1.0), "mean: must be finite numbers"),
        (lambda: wrapped_normal_bins(0.0, np.array([True, False])), "variance: must be real numbers, got bools"),
        (lambda: bin_leak(-1.0), "angle_sigma: an angle spread >= 0 rad, got -1"),
        (lambda: heldout_curves(GRID, POOL, POINTS, alphas=5.0), "alphas: a sequence of rules"),
        (lambda: heldout_curves(GRID, POOL, POINTS, alphas=["eb", "nope"]), "alphas: each must be one of"),
        (lambda: likelihood_curves(GRID, POINTS[:2], POINTS, [1]), r"fit: an \(x, y, angles\) tuple .* got a 2-tuple"),
        (lambda: likelihood_curves(GRID, POINTS, None, [1]), "evaluation: an .* got a NoneType"),
        (lambda: atc_hourly.load_hours(".", [9], None), "parts: each of train, test at most once, got None"),
        (lambda: write_curated_csv({}, "x.csv"), r"tracks: expected a Tracks .*, got dict"),
        (lambda: speeds_from_positions([1], ["a"], [1.0], [1.0]), "speeds_from_positions: time: must be real numbers"),
        (lambda: CliffMap.from_components([], np.zeros((0, 2))), "components: no location"),
    ],
)
def test_a_wrong_argument_is_named(call, message):
    with pytest.raises(ValueError, match=message):
        call()


@pytest.mark.parametrize("chunk_bytes", [-1, 0, 2.5, True])
def test_chunk_bytes_must_be_a_positive_whole_number(tmp_path, chunk_bytes):
    path = tmp_path / "t.csv"
    path.write_text("time,person_id,x,y,velocity,motion_angle\n0,1,0,0,1,0\n")
    with pytest.raises(ValueError, match="chunk_bytes must be a whole number of bytes from 1 to 2\\^31"):
        iter_curated_csv(path, "m", chunk_bytes=chunk_bytes)
    assert sum(len(t) for t in iter_curated_csv(path, "m", chunk_bytes=1)) == 1


@pytest.fixture(scope="module")
def dirichlet():
    return DirichletMap.create(uniform_prior(shape=(2, 2)), 5.0)


@pytest.mark.parametrize(
    "alpha, message",
    [
        (-1.0, "alpha: must be >= 0"),
        ("a", "alpha: must be a number >= 0 or an array of them"),
        (np.nan, "alpha: must be finite"),
        (np.ones(3), r"alpha: shape \(3,\) does not fit the cells \(2, 2\)"),
        (np.ones((2, 2, 1)), "without the k axis"),
    ],
)
def test_with_alpha_checks_like_create(dirichlet, alpha, message):
    with pytest.raises(ValueError, match=message):
        dirichlet.with_alpha(alpha)


def test_with_alpha_stays_traceable(dirichlet):
    grad = jax.grad(lambda a: dirichlet.with_alpha(a).log_marginal().sum())(2.0)
    assert np.isfinite(grad)
    assert dirichlet.with_alpha(np.full((2, 2), 3.0)).mean().shape == (2, 2, 8)


def test_posterior_never_grows_the_cell_axes():
    prior, counts = uniform_prior(shape=(2, 2)), np.zeros((2, 2, 8))
    with pytest.raises(ValueError, match=r"alpha of shape \(2, 2, 1\) does not fit the cells \(2, 2\)"):
        posterior(prior, counts, np.ones((2, 2, 1)))
    assert posterior(prior, counts, np.ones((2, 1))).shape == (2, 2, 8)


def test_wrapped_normal_bins_take_any_spread_without_overflow():
    with np.errstate(over="raise"):
        huge = wrapped_normal_bins(0.3, 1e300)
    np.testing.assert_allclose(huge, np.full(8, 1 / 8), rtol=1e-6)
    assert wrapped_normal_bins(jnp.zeros(3), jnp.ones(3)).shape == (3, 8)
    np.testing.assert_allclose(jax.jit(wrapped_normal_bins)(0.1, 0.2), wrapped_normal_bins(0.1, 0.2), rtol=1e-6)
    assert bin_leak(1e200) == pytest.approx(7 / 8)
    wide = CliffMap.from_components([[(0.0, 1.0, np.eye(2) * 1e300, 1.0)]], np.zeros((1, 2)))
    with np.errstate(over="raise"):
        np.testing.assert_allclose(location_probabilities(wide)[0], np.full(8, 1 / 8), rtol=1e-6)


def test_two_observations_at_one_time_have_no_speed():
    speed = speeds_from_positions([1, 1, 1], [0.0, 1.0, 1.0], [0.0, 1.0, 2.0], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(speed, [1.0, np.nan, np.nan])


def test_zero_dimensional_jax_and_numpy_numbers_are_scalars():
    assert scalar(jnp.float32(2.5), "x") == 2.5
    assert scalar(np.array(3), "x") == 3.0
    assert scalar(jnp.int32(4), "x") == 4.0
    for bad in (jnp.bool_(True), jnp.array([1.0]), jnp.complex64(1)):
        with pytest.raises(ValueError, match="x: a finite number"):
            scalar(bad, "x")
    with pytest.raises(ValueError, match="a traced value"):
        jax.jit(lambda v: scalar(v, "x"))(1.0)


GRID_23 = Grid((0.0, 0.0), 1.0, (2, 3))


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: cumulative_counts(None, *POINTS, [1]), "grid: expected a bff_jax.Grid, got NoneType"),
        (lambda: cumulative_counts(GRID_23, *POINTS, [1], index_offset="a"), "index_offset: a row index"),
        (lambda: cumulative_counts(GRID_23, *POINTS, [1], index_offset=2**40), "index_offset: a row index"),
        (lambda: direction_bins(0.1, k=2**31), r"k must be a positive integer number of direction bins \(at most"),
        (lambda: bin_centres(10**9), "at most 1024"),
        (lambda: sample_sizes(None), "n_observations: must be a whole number"),
        (lambda: sample_sizes(10, stop="a"), "stop: must be a whole number"),
        (lambda: sample_sizes(10**12, 1), "sample sizes, more than 1,000,000"),
        (lambda: sample_sizes(10.5, 3), "n_observations: must be a whole number"),
        (lambda: percent_of_range(None, 0.1, 1), "value: a finite number"),
        (lambda: period_index(np.zeros(1), 3600, utc_offset_s=None), "utc_offset_s: seconds within one cycle"),
        (lambda: period_index(np.zeros(1), 5e-324), "more than 2\\^31"),
        (lambda: people_sizes(2**63), "n_people: must be an int from 0 to 2\\^62"),
        (lambda: CliffMap.from_components(None, [[0, 0]]), "components: a list with one list"),
        (lambda: CliffMap.from_components([5], [[0, 0]]), "components: a list with one list"),
        (lambda: DirichletMap.create("x", 5.0), "prior: must be real numbers"),
        (lambda: read_curated_csv(None, "m"), "path: a file name, got None"),
        (lambda: read_ros_map(5), "yaml_path: a file name, got 5"),
        (lambda: scores_from_counts(uniform_prior(shape=(2, 3)), np.zeros((2, 3, 8), np.int32), 0), "nothing to score"),
    ],
)
def test_a_wrong_argument_is_named_too(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_lists_stay_valid_inside_the_jitted_counts():
    np.testing.assert_array_equal(
        cumulative_counts(GRID_23, [0.5], [0.5], [0.0], [1]),
        cumulative_counts(GRID_23, *map(np.array, ([0.5], [0.5], [0.0])), [1]),
    )
    assert period_counts(GRID_23, [0.5], [0.5], [0.0], [0], 1).shape == (1, 2, 3, 8)


def test_half_precision_counts_and_priors_are_computed_in_float32():
    np.testing.assert_allclose(floor_field(np.array([40000, 40000], np.float16)), [0.5, 0.5])
    dm = DirichletMap.create(np.full(8, 1 / 8, np.float16), 5.0, np.full(8, 10_000))
    np.testing.assert_allclose(dm.mean(), np.full(8, 1 / 8), rtol=1e-6)
    assert np.isfinite(dm.variance()).all()


def test_tracks_columns_must_fit_together():
    one, two = np.ones(1), np.ones(2)
    with pytest.raises(ValueError, match="the columns must be 1-D of one length"):
        Tracks(one, np.array([1]), two, one, one, one)
    with pytest.raises(ValueError, match="person_id must be integers, got float64"):
        Tracks(one, np.array([1.5]), one, one, one, one)


A = np.array([0.5])


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: GRID_23.cell_index("1", "1"), "x, y: must be real numbers of metres, got <U1"),
        (lambda: GRID_23.cell_index(True, False), "x, y: must be real numbers of metres, got bool"),
        (lambda: count_outside(GRID_23, None, None), "x: must be real numbers, got object"),
        (lambda: Grid((0, 0), 1.0, (1e308, 3)), r"Grid: 1e\+308 x 3 cells, more than"),
        (lambda: Grid.covering(0, 0, 1, 1, 2**1100), r"resolution 1358298529049385849277351428359266778603\d+\.\.\."),
        (lambda: OccupancyMap.from_occupied([["a"]]), "occupied must be bools"),
        (lambda: OccupancyMap.from_occupied([[np.nan]]), "occupied must be bools"),
        (lambda: OccupancyMap.from_occupied(np.zeros((2, 2))).crop(None, 0, 1, 1), "crop: x_min: a finite number"),
        (lambda: OccupancyMap.from_occupied(np.zeros((2, 2))).pixel_centre(1.5, "a"), "image_col: must be real"),
        (lambda: motion_angles_from_positions(np.array([None, None]), [0, 1], [0, 1], [0, 0]), "person_id must be"),
        (lambda: motion_angles_from_positions([np.nan, 1], [0, 1], [0, 1], [0, 0]), "1 NaN or infinite ids"),
        (lambda: speeds_from_positions([1, 1], [0, 1], [0, 3], [0, 4j]), "y: complex numbers are not allowed"),
        (lambda: score_report(np.full((2, 3, 8), "x", object), GRID_23, A, A, A), "model: must be real numbers"),
        (lambda: score_report("abc", GRID_23, A, A, A), "model: must be real numbers"),
        (lambda: posterior(None, np.ones(8), 5.0), "prior: must be an array of shape"),
        (lambda: hierarchical_posterior(np.full(8, 1 / 8), np.ones((1, 2, 3, 8)), np.ones(5), 1.0), "alpha: shape"),
        (lambda: wrapped_normal_bins([0.0, 1.0], [0.1, 0.2, 0.3]), "shapes do not broadcast"),
        (lambda: cliff_from_probabilities(uniform_prior(shape=(2, 3)), GRID_23, speed="1"), "speed: a number of m/s"),
        (lambda: cliff_from_probabilities(uniform_prior(shape=(2, 3)), GRID_23, speed=np.array(["1"])), "got text"),
        (lambda: cliff_from_probabilities(np.zeros((2, 3, 8)), GRID_23), "probabilities: no cell has a model"),
        (lambda: cliff_prior(_one_location(), GRID_23, uniform_weight=True), "uniform_weight: a number from 0 to 1"),
        (
            lambda: CliffMap.from_components([[(0, 1, np.eye(2) * 0.1, 1)]], [[0, 0]], observation_ratio=["x"]),
            "observation_ratio: must be real numbers, got text",
        ),
        (lambda: likelihood_curves(GRID_23, POINTS, POINTS, [0, 1], priors=[1]), "priors: a mapping name -> prior"),
        (
            lambda: likelihood_curves(GRID_23, POINTS, POINTS, [0, 1], priors={"uniform": np.full(8, 1 / 8)}),
            r"priors\[.uniform.\]: the name of the built-in uniform curve",
        ),
        (lambda: likelihood_curves(GRID_23, POINTS, POINTS, [0, 1], alpha=np.ones(2)), "alpha: one number >= 0"),
    ],
)
def test_a_wrong_argument_is_named_in_the_fourth_pass(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def _one_location():
    return CliffMap.from_components([[(0.0, 1.0, np.eye(2) * 0.1, 1.0)]], np.array([[0.5, 0.5]]))


def test_a_cliff_prior_takes_numpy_numbers():
    prior = cliff_prior(_one_location(), GRID_23, uniform_weight=np.float32(0.5))
    np.testing.assert_allclose(np.asarray(prior).sum(-1), 1, rtol=1e-6)


def test_curves_from_counts_checks_its_counts():
    q, e = np.zeros((1, 2, 3, 8), np.int32), np.ones((2, 3, 8), np.int32)
    with pytest.raises(ValueError, match="n_eval: must be a whole number of observations >= 48"):
        curves_from_counts(q, e, [0], GRID_23, 10, 0, 0)
    with pytest.raises(ValueError, match=r"n_eval: must be a whole number of observations >= 48, got 48\.5"):
        curves_from_counts(q, e, [0], GRID_23, 48.5, 0, 0)
    with pytest.raises(ValueError, match="cum_counts: 48 entries are negative"):
        curves_from_counts(-np.ones((1, 2, 3, 8)), e, [0], GRID_23, 48, 0, 0)
    with pytest.raises(ValueError, match=r"cum_counts: expected shape \(2, 2, 3, 8\) \(one per size\)"):
        curves_from_counts(q, e, [0, 1], GRID_23, 48, 1, 0)
    with pytest.raises(ValueError, match=r"eval_counts: expected shape \(2, 3, k\)"):
        curves_from_counts(q, e[:1], [0], GRID_23, 48, 0, 0)
    assert curves_from_counts(q, e, [0], GRID_23, 48, 0, 0).n_eval_outside == 0


def test_huge_values_give_no_overflow_warning():
    with np.errstate(all="raise"):
        assert int(direction_bins(1e308)) in range(8)
        np.testing.assert_allclose(np.asarray(wrapped_normal_bins(1e308, 0.1)).sum(), 1, rtol=1e-6)
        assert np.isnan(motion_angles_from_positions([1, 1], [0, 1], [-1e308, 1e308], [0, 1e308])).all()
        assert np.isinf(speeds_from_positions([1, 1], [0, 5e-324], [0, 3], [0, 4])).all()
    np.testing.assert_allclose(
        direction_bins(np.array([np.pi / 8, 1e7])), direction_bins(np.array([np.pi / 8, 1e7 % (2 * np.pi)]))
    )


def test_text_keys_only_in_provenance(tmp_path):
    from bff_jax.io.model_file import save_model

    dm = DirichletMap.create(uniform_prior(shape=(2, 3)), 5.0)
    for provenance in ({1: 2}, {"a": [{None: 1}]}):
        with pytest.raises(ValueError, match="is not text"):
            save_model(tmp_path / "m.npz", dm, GRID_23, provenance)
    assert not (tmp_path / "m.npz").exists()


def test_writers_refuse_images_elsewhere_and_positions_past_their_unit(tmp_path):
    from bff_jax.io.maps import OccupancyMap, write_ros_map

    occupancy = OccupancyMap.from_occupied(np.zeros((2, 2), bool))
    with pytest.raises(ValueError, match="image_name must be a file name beside the YAML"):
        write_ros_map(occupancy, tmp_path / "m.yaml", image_name="../x.pgm")
    far = Tracks(np.zeros(1), np.array([1]), np.array([1e308]), np.zeros(1), np.ones(1), np.zeros(1))
    with pytest.raises(ValueError, match="positions past 1e308 mm cannot be written in mm"):
        write_curated_csv(far, tmp_path / "far.csv", "mm")
    assert not list(tmp_path.iterdir())


def test_readers_drop_rows_of_non_finite_time(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("time,person_id,x,y,velocity,motion_angle\n1e400,1,0,0,1,0\n1,1,1,0,1,0\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tracks = read_curated_csv(path, "m")
    assert tracks.time.tolist() == [1.0] and tracks.n_dropped == 1


P4 = np.full((2, 3, 4), 0.25)
C4 = np.ones((2, 3, 4), np.int32)


def _motion_map():
    from bff_jax.predict.rollout import motion_map

    return motion_map(np.full((2, 2, 4), 0.25), Grid((0.0, 0.0), 1.0, (2, 2)))


def _rollout(**kwargs):
    from bff_jax.predict.rollout import rollout

    args = {"steps": 3, "samples": 2, "dt": 0.4} | kwargs
    heading = args.pop("heading", [0.0])
    return rollout(jax.random.key(0), _motion_map(), [1], [[1.0, 1.0]], [1.0], heading, **args)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: fit_alpha_per_cell(P4, C4, steps=2**31 - 1), "steps: a whole number of Adam steps from 1 to"),
        (lambda: fit_alpha_per_cell(P4, C4, steps=0), "steps: a whole number of Adam steps"),
        (lambda: fit_alpha_per_cell(P4, C4, steps=2.5), "steps: a whole number of Adam steps"),
        (lambda: fit_alpha_per_cell(P4, C4, feature=np.ones(5)), "feature: shape"),
        (lambda: fit_alpha_heldout(P4, C4, np.ones(4)), "heldout_counts: expected the counts' shape"),
        (lambda: _rollout(tries=10**9), "tries: at most 64"),
        (lambda: _rollout(heading=[1e39]), "heading: radians within"),
        (lambda: resample_index([1, 1, 1], [0.0, np.nan, 1.0]), "time: must be finite numbers"),
        (lambda: resample_index([1, 1], [0.0, 1.0], period="1"), "period: positive seconds"),
        (lambda: resample_index([1, 1], [0.0, 1.0], period=1e-300), "period: positive seconds"),
        (lambda: learning_speed(GRID_23, [1], [0.5], [0.5], [0.0, 1.0]), "x, y and angles must have the same shape"),
        (lambda: learning_speed(GRID_23, [1, 1], A, A, A), "person_id: shape"),
        (lambda: learning_speed(GRID_23, [1], A, A, A, level="0.9"), "level: must lie in"),
        (lambda: window_scale(0.4, 0), "map_resolution: positive metres per pixel"),
        (lambda: window_scale(np.nan, 0.1), "input_resolution: positive metres per pixel"),
        (lambda: window_scale(-0.4, -0.1), "positive metres per pixel"),
        (lambda: window_scales(0.4, 0.1, multiples="ab"), "multiples: whole numbers >= 1"),
        (lambda: DirichletMap.create(P4, 5.0, counts="x"), "counts: must be real numbers"),
        (lambda: Tracks(["a"], [1], [0.0], [0.0], [1.0], [0.0]), "Tracks: time: must be real numbers"),
        (lambda: atc_hourly.load_hours(".", [9], ("train", "train")), "parts: each of train, test at most once"),
        (lambda: CliffMap.from_components([[(0.0, 1.0, np.eye(2), 1.0)]] * 2, [[-1e308, 0], [1e308, 0]]), "past 1e"),
    ],
)
def test_a_wrong_argument_is_named_in_the_fifth_pass(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_no_alpha_is_fitted_where_every_alpha_scores_minus_infinity():
    prior = P4.copy()
    prior[0, 0] = [0.5, 0.5, 0.0, 0.0]
    held = np.zeros((2, 3, 4))
    held[0, 0, 3] = 1
    with pytest.raises(ValueError, match="every alpha gives a held-out observation probability 0"):
        fit_alpha_heldout(prior, np.zeros((2, 3, 4), np.int32), held)


def test_float16_counts_are_updated_in_float32():
    dm = DirichletMap.create(np.full((2, 4), 0.25), 5.0, counts=np.full((2, 4), 6e4, np.float16))
    np.testing.assert_allclose(dm.update(np.full((2, 4), 6e4, np.float16)).mean(), 0.25, rtol=1e-6)


def test_a_float16_model_is_scored_in_float32():
    from bff_jax.calibration import temper_scores
    from bff_jax.scores import scores_from_counts

    model = np.zeros((1, 1, 8))
    model[0, 0] = [0.7] + [0.3 / 7] * 7
    held = np.zeros((1, 1, 8), np.int64)
    held[0, 0, 0] = 70_000  # past float16's 65,504
    half, single = (scores_from_counts(model.astype(t), held, 70_000) for t in (np.float16, np.float32))
    assert half.likelihood == pytest.approx(single.likelihood, rel=1e-3)
    assert half.log_score == pytest.approx(single.log_score, rel=1e-3) and half.brier == pytest.approx(0.1029, abs=1e-3)
    assert np.isfinite(temper_scores(model.astype(np.float16), held, 70_000, [0.0, 1.0])).all()


def test_cumulative_counts_sizes_and_offsets_past_int32_do_not_wrap():
    from bff_jax.floor_field import cumulative_counts

    grid, x, a = Grid((0.0, 0.0), 1.0, (1, 1)), np.full(10, 0.5), np.zeros(10)
    totals = np.asarray(cumulative_counts(grid, x, x, a, [0, 3, 2**31, 2**40])).sum((1, 2, 3))
    np.testing.assert_array_equal(totals, [0, 3, 10, 10])
    past = np.asarray(cumulative_counts(grid, x, x, a, np.array([0, 5, 2**63, 2**64 - 1], np.uint64)))
    np.testing.assert_array_equal(past.sum((1, 2, 3)), [0, 5, 10, 10])  # not wrapped to negative sizes
    with pytest.raises(ValueError, match=r"index_offset: 2,147,483,643 \+ 10 observations pass the int32 row"):
        cumulative_counts(grid, x, x, a, [2**31 - 1], index_offset=2**31 - 5)


def test_integer_and_float16_angles_bin_as_their_float64_values():
    from bff_jax.directions import direction_bins

    ints = np.array([-8, -1, 0, 3, 123_456_789, 2**40, 2**62])
    np.testing.assert_array_equal(direction_bins(ints), direction_bins(ints.astype(np.float64)))
    assert int(direction_bins(2**40)) == int(direction_bins(2.0**40)) == 5
    assert int(direction_bins(np.float16(1.0))) == 1  # no overflow warning from the float16 comparison


def test_the_curated_writer_keeps_what_the_reader_reads_and_refuses_what_it_would_refuse(tmp_path):
    from bff_jax.io.tracks import read_curated_csv

    one = np.ones(3)
    times = np.array([1351651349.348, 1351651349.351, 1351651349.354])  # ATC milliseconds, 3 ms apart
    angle = np.array([np.pi / 8 - 2e-6, 0.1, -6.28])  # just below a bin edge stays below it
    tracks = Tracks(times, np.array([1, 1, 2]), np.array([0.0, 1.2345678, 2.5]), one, one, angle)
    for unit in ("m", "cm", "mm"):
        back = read_curated_csv(write_curated_csv(tracks, tmp_path / f"t_{unit}.csv", unit), unit)
        np.testing.assert_allclose(back.time, times, rtol=0, atol=1e-6)
        np.testing.assert_allclose(back.x, tracks.x, rtol=0, atol=1e-6)
        np.testing.assert_allclose(back.motion_angle, angle, rtol=0, atol=1e-9)
    for change, message in (
        ({"person_id": np.array([2**63 + 5, 1, 2], np.uint64)}, "person_id 9,223,372,036,854,775,813 does not fit"),
        ({"velocity": np.array([1.0, -1.0, 1.0])}, r"velocity: a speed is below 0 or infinite \(row 1\)"),
        ({"motion_angle": np.array([0.0, 0.0, 100.0])}, r"motion_angle: an angle lies beyond \+-2 pi \(row 2\)"),
    ):
        fields = {f: getattr(tracks, f) for f in ("time", "person_id", "x", "y", "velocity", "motion_angle")}
        with pytest.raises(ValueError, match=message):
            write_curated_csv(Tracks(**(fields | change)), tmp_path / "bad.csv")
    with pytest.raises(ValueError, match="no rows to write"):
        write_curated_csv(tracks[:0], tmp_path / "empty.csv")
    assert not (tmp_path / "bad.csv").exists() and not (tmp_path / "empty.csv").exists()


def test_a_hex_person_id_is_refused_not_merged_with_its_decimal_twin(tmp_path):
    from bff_jax.io.tracks import read_curated_csv

    path = tmp_path / "hex.csv"
    path.write_text("time,person_id,x,y,velocity,motion_angle\n0,0x10,1,2,1.0,0.5\n1,16,2,2,1.0,0.5\n")
    with pytest.raises(ValueError, match=r"hex\.csv, line 2: non-numeric field 'person_id': '0x10'"):
        read_curated_csv(path, "m")


def test_a_step_to_or_from_a_row_of_unknown_time_has_no_direction():
    from bff_jax.trajectories import motion_angles_from_positions

    angles = motion_angles_from_positions([1, 1, 1], [0.0, np.nan, 2.0], [0.0, 1.0, 2.0], [0.0, 0.0, 0.0])
    assert angles[0] == 0.0 and np.isnan(angles[1])  # the NaN row was ordered last and given a step's angle


def test_mean_speeds_refuse_a_negative_speed():
    from bff_jax.cliff_maps import mean_speeds

    with pytest.raises(ValueError, match=r"speed: 1 observations below 0 m/s \(the slowest -5\)"):
        mean_speeds(Grid((0.0, 0.0), 1.0, (2, 2)), [0.5, 1.5], [0.5, 0.5], [0.0, 0.0], [-5.0, 1.0])


def test_a_rollout_step_past_a_day_is_refused_not_nan():
    from bff_jax.predict.rollout import motion_map, rollout

    p = np.zeros((2, 2, 8), np.float32)
    p[..., 0] = 1
    mod = motion_map(p, Grid((0.0, 0.0), 1.0, (2, 2)))
    with pytest.raises(ValueError, match="dt: the step must be positive seconds, at most 1e"):
        rollout(jax.random.key(0), mod, [1], [[0.5, 0.5]], [0.0], [0.0], steps=1, samples=1, dt=1e300)


def test_generators_are_read_once_not_used_up_by_a_check():
    from bff_jax.heldout import people_sizes
    from bff_jax.tables import markdown_table

    assert markdown_table(["a"], (r for r in [[1], [2]])) == "| a |\n|---|\n| 1 |\n| 2 |\n"
    assert markdown_table(["a", "b"], [["x|y", "z\nw"]]) == "| a | b |\n|---|---|\n| x\\|y | z w |\n"
    with pytest.raises(ValueError, match="markdown_table: header: one or more cells"):
        markdown_table([], [])
    np.testing.assert_array_equal(people_sizes(100, (m for m in (1, 2, 5))), people_sizes(100, (1, 2, 5)))
    for bad in (lambda: markdown_table(["a"], None), lambda: markdown_table(["a"], [1]), lambda: people_sizes(9, 2)):
        with pytest.raises(ValueError, match=r"markdown_table: header must be|per_decade: must be whole numbers"):
            bad()


def test_deep_nesting_nul_bytes_and_complex_keys_are_named(tmp_path):
    from bff_jax import read_ros_map
    from bff_jax.calibration import read_calibration
    from bff_jax.io.model_file import save_model
    from bff_jax.io.tracks import read_curated_csv
    from bff_jax.pretrained import read_manifest

    deep = tmp_path / "deep.yaml"
    deep.write_text("image: m.pgm\nx: " + "[" * 20_000 + "]" * 20_000 + "\n")
    keyed = tmp_path / "keyed.yaml"
    keyed.write_text("? [a, b]\n: 1\n")
    (tmp_path / "net").mkdir()
    (tmp_path / "net" / "calibration.json").write_text("[" * 100_000)
    manifest = tmp_path / "manifest.json"
    manifest.write_text("[" * 100_000)
    nested: list = []
    for _ in range(100_000):
        nested = [nested]
    dirichlet = DirichletMap.create(np.full((1, 1, 8), 1 / 8), 5.0)
    for call, message in (
        (lambda: read_ros_map(deep), r"deep\.yaml: lists and mappings nest more than 16 deep \(line 2\)"),
        (lambda: read_ros_map(keyed), r"keyed\.yaml: a key at line 1 is a list or mapping, not a name"),
        (lambda: read_calibration(tmp_path / "net"), r"calibration\.json: JSON nested too deep to read"),
        (lambda: read_manifest(manifest), r"manifest\.json: JSON nested too deep to read"),
        (
            lambda: save_model(tmp_path / "m.npz", dirichlet, Grid((0.0, 0.0), 1.0, (1, 1)), {"a": nested}),
            "save_model: provenance is nested too deep to write as JSON",
        ),
        (lambda: read_curated_csv(tmp_path / "a\x00b.csv", "m"), "path: a file name cannot hold a NUL byte"),
    ):
        with pytest.raises(ValueError, match=message):
            call()
    assert not (tmp_path / "m.npz").exists()


def test_sizes_that_would_take_the_machine_are_refused_before_any_allocation(tmp_path):
    from matplotlib.figure import Figure

    from bff_jax.periods import period_counts
    from bff_jax.plots import block_means, save_figure

    grid = Grid((0.0, 0.0), 1.0, (3, 3))
    for call, message in (
        (lambda: uniform_prior(8, (10**6, 10**6)), r"shape: \(1000000, 1000000\) holds 1e\+12 cells, more than"),
        (lambda: uniform_prior(1024, (10**4, 10**4)), "uniform_prior: 100,000,000 cells x 1024 bins would need"),
        (lambda: period_counts(grid, [0.5], [0.5], [0.0], np.array([0]), 2 * 10**7), "n_periods: .* from 1 to 86,400"),
        (lambda: save_figure(Figure(), tmp_path / "f.png", dpi=10**6), "dpi: a whole number of dots per inch"),
        (lambda: save_figure(Figure(), None), "save_figure: path: a file name"),
        (lambda: block_means(np.full((3, 3, 8), 1 / 8), grid, 0), "block: a whole number of cells >= 1"),
        (lambda: block_means(np.full((2, 3, 8), 1 / 8), grid, 2), r"model of shape \(2, 3, 8\) is not"),
    ):
        with pytest.raises(ValueError, match=message):
            call()
    means, coarse = block_means(np.full((3, 3, 8), 1 / 8), grid, 10**6)  # one block holds the grid already
    assert means.shape == (1, 1, 8) and coarse.shape == (1, 1)
    assert not list(tmp_path.iterdir())


def test_float128_timedelta_and_ragged_inputs_are_named():
    from bff_jax.calibration import temper
    from bff_jax.floor_field import count_outside, transition_counts
    from bff_jax.scores import scores_from_counts

    p8, ones, wide = np.full(8, 1 / 8), np.ones(8), np.longdouble
    grid = Grid((0.0, 0.0), 1.0, (1, 1))
    for call, message in (
        (lambda: posterior(p8.astype(wide), ones, 1.0), "prior: float128 is wider than the float64 JAX computes"),
        (lambda: posterior(p8, ones, wide(1)), "alpha: float128 is wider"),
        (lambda: posterior(p8, ones.astype("m8[s]"), 1.0), r"counts: must be real numbers, got timedelta64\[s\]"),
        (lambda: posterior([[0.5, 0.5], [1.0]], ones, 1.0), "prior: must be real numbers of one shape, got list"),
        (lambda: DirichletMap.create(p8, 1.0, ones.astype("m8[s]")), "counts: must be real numbers, got timedelta"),
        (lambda: DirichletMap.create(p8, 1.0, ones.astype(wide)), "counts: float128 is wider"),
        (lambda: direction_bins(np.ones(3, wide)), "angles: float128 is wider"),
        (lambda: transition_counts(grid, [0.5], [0.5], np.ones(1, wide)), "angles: float128 is wider"),
        (lambda: scores_from_counts([[[1.0]] * 8, [1.0]], np.ones((1, 1, 8)), 8), "model: must be real numbers of"),
        (lambda: temper([[0.5, 0.5], [1.0]], 0.5), "prior: must be real numbers of one shape"),
        (lambda: count_outside(grid, [[0.5], [1.0, 2.0]], [0.5]), "x: must be real numbers of one shape"),
        (lambda: OccupancyMap([[0, 0], [0]], grid), "OccupancyMap: values: must be real numbers of one shape"),
        (lambda: Tracks([[0.0], [1.0, 2.0]], [1], [0.0], [0.0], [1.0], [0.0]), "Tracks: time: must be real numbers"),
    ):
        with pytest.raises(ValueError, match=message):
            call()


def test_person_ids_and_people_counts_are_checked_where_people_are_counted():
    from bff_jax.effective_counts import people_per_cell
    from bff_jax.likelihood import curves_from_counts
    from bff_jax.trajectories import people_seen

    grid = Grid((0.0, 0.0), 1.0, (1, 1))
    cum = np.zeros((1, 1, 1, 8), np.int32)
    cum[0, 0, 0, 0] = 4
    held = np.ones((1, 1, 8), np.int32)
    for call, message in (
        (lambda: people_seen([3, 3, 1, 2], [1.7]), "sizes: a 1-D array of whole numbers of observations"),
        (lambda: people_per_cell(grid, [np.nan, 1.0], [0.5, 0.5], [0.5, 0.5]), "person_id: a 1-D array of whole"),
        (lambda: people_per_cell(grid, ["a", "b"], [0.5, 0.5], [0.5, 0.5]), "person_id: must be real numbers"),
        (
            lambda: curves_from_counts(cum, held, [4], grid, 8, 4, 0, {}, "fit-people", cum_people=-np.ones((1, 1, 1))),
            "cum_people: 1 entries are negative",
        ),
        (
            lambda: curves_from_counts(
                cum, held, [4], grid, 8, 4, 0, {}, "fit-people", cum_people=np.full((1, 1, 1), 9)
            ),
            "cum_people: whole numbers of people, from 1 to N",
        ),
    ):
        with pytest.raises(ValueError, match=message):
            call()


def test_maps_grids_and_counts_of_the_training_windows_are_checked():
    from bff_jax.prior.prior_maps import free_cells
    from bff_jax.prior.windows import occupancy_values, training_pairs, windows_at

    grid = Grid((0.0, 0.0), 1.0, (2, 2))
    occupancy = OccupancyMap(np.zeros((20, 20), np.int8), Grid((0.0, 0.0), 0.1, (20, 20)))
    negative = np.zeros((2, 2, 8))
    negative[..., 0], negative[..., 1] = 2, -1
    for call, message in (
        (lambda: training_pairs(occupancy, grid, negative, 1, 4), "counts: 4 entries are negative"),
        (lambda: training_pairs(occupancy, grid, np.ones((2, 2, 8)), 1, 4, min_count="1"), "min_count: a whole"),
        (lambda: training_pairs(occupancy, None, np.ones((2, 2, 8)), 1, 4), "grid"),
        (lambda: occupancy_values(None), "occupancy: an OccupancyMap"),
        (lambda: windows_at(None, [0.0], [0.0], 1, 4), "windows_at: occupancy: an OccupancyMap"),
        (lambda: free_cells(None, grid), "occupancy: an OccupancyMap"),
        (lambda: learning_speed(grid, np.ones((2, 2), int), *np.ones((3, 2, 2)), 0.9), "person_id: a 1-D array"),
    ):
        with pytest.raises(ValueError, match=message):
            call()


def test_a_covering_grid_ends_at_a_far_side_that_is_an_edge_to_rounding():
    assert Grid.covering(0.0, 0.0, 0.07, 0.07, 0.01).shape == (7, 7)  # 0.07 / 0.01 = 7.000000000000001
    assert Grid.covering(0.0, 0.0, 1.0, 1.0, 0.1).shape == (10, 10)
    from decimal import Decimal

    assert Grid.covering(np.array(0.0), 0, Decimal(1), 1, Decimal("0.5")).shape == (2, 2)  # what Grid takes
    assert Grid.covering(0.0, 0.0, 1.05, 0.5, 0.1).shape == (5, 11)
    sides = [(n, r) for n in range(1, 120) for r in (0.01, 0.05, 0.1, 0.3, 0.7)]
    assert all(Grid.covering(0.3, -2.1, 0.3 + n * r, -2.1 + n * r, r).shape == (n, n) for n, r in sides)


def test_a_grid_takes_no_bools_and_no_unordered_pairs():
    for args in (((0, 0), 1.0, (np.True_, 3)), ((0, 0), True, (1, 3)), ((np.False_, 0), 1.0, (1, 3))):
        with pytest.raises(ValueError, match="Grid: origin, resolution and shape are numbers, not bools"):
            Grid(*args)
    for args, name in ((({0.0, 1.0}, 1.0, (2, 2)), "origin"), (((0, 0), 1.0, {"rows": 2, "cols": 2}), "shape")):
        with pytest.raises(ValueError, match=f"Grid: {name} must be an ordered pair"):  # a set has no order
            Grid(*args)


def test_track_helpers_name_their_arguments(tmp_path):
    ones = np.ones(1, np.int64)
    from bff_jax.io.tracks import read_curated_csv
    from bff_jax.trajectories import median_interval, resample_mask, trajectory_ends

    path = tmp_path / "t.csv"
    path.write_text("time,person_id,x,y,velocity,motion_angle\n0,1,0,0,1.0,0.5\n1,1,1,0,1.0,0.5\n")
    assert len(read_curated_csv(path, "m", min_speed=np.float32(0.5))) == 2  # NumPy scalars are numbers
    assert resample_mask([1, 1], [0.0, 1.0], np.int64(1)).all()
    part = Tracks(ones, ones.astype(np.int64), ones, ones, ones, ones, n_dropped=np.int8(100))
    assert Tracks.concatenate([part, part]).n_dropped == 200  # not int8's -56
    for call, message in (
        (lambda: Tracks.concatenate([1, 2]), "Tracks.concatenate: parts must be a list of Tracks"),
        (lambda: Tracks(ones, ones, ones, ones, ones, ones)[0], "Tracks: rows are selected by a slice, index array"),
        (
            lambda: Tracks(ones, ones, ones, ones, ones, ones, n_dropped=-1),
            "Tracks: n_dropped must be a whole number of rows >= 0",
        ),
        (lambda: trajectory_ends(5), "person_id: must be 1-D"),
        (lambda: median_interval([1, 1], ["a", "b"]), "time: must be real numbers"),
        (lambda: median_interval([1, 1, 2], [0.0, 1.0]), "person_id, time: must be 1-D of equal length"),
        (lambda: resample_mask([1, 1], [0.0, 1.0], True), "rate_hz: must be a positive number"),
    ):
        with pytest.raises(ValueError, match=message):
            call()


def test_period_and_training_helpers_refuse_what_they_would_use_wrongly():
    from bff_jax.periods import all_day_maps, fit_period_alphas
    from bff_jax.prior.train import TrainConfig, centre_loss, epoch_order, validation_loss

    p8, ones = np.full(8, 1 / 8), np.ones((2, 8))
    for call, message in (
        (lambda: all_day_maps(p8, ones, -5.0), "alpha: must be >= 0"),  # gave negative probabilities
        (lambda: all_day_maps("x", ones, 5.0), "prior: must be real numbers"),
        (lambda: all_day_maps(np.full(4, 0.25), np.array([3, 0, 0, 0]), 5.0), r"counts: expected \(T, \.\.\., 4\)"),
        (lambda: all_day_maps(np.full(4, 0.25), np.zeros((2, 3)), 5.0), r"counts: expected \(T, \.\.\., 4\)"),
        (lambda: all_day_maps(p8, np.zeros((2, 1, 8)), 5.0, np.zeros((3, 8))), r"base_counts: expected shape"),
        (lambda: all_day_maps(p8, np.zeros((2, 1, 8)), np.full(3, 5.0)), r"alpha: shape \(3,\) does not fit"),
        (lambda: fit_period_alphas(p8[None], ones[:1], default="x"), "default: an alpha >= 0, or NaN"),
        (lambda: centre_loss(ones, ones, "x"), "kind: one of mse, kl, dm"),  # was MSE, silently
        (lambda: epoch_order(TrainConfig(), 0, 3, [np.nan, 1, 1]), "weights: must be finite numbers"),
        (lambda: epoch_order(TrainConfig(), 0, 3, [0, 0, 0]), r"weights: \(3,\) numbers >= 0, not all 0"),
        (lambda: validation_loss(np.ones((2, 8)), np.ones((3, 8)), "mse", 5.0), r"preds \(n, k\) or \(n, k \+ 1\)"),
    ):
        with pytest.raises(ValueError, match=message):
            call()


def test_the_shipped_priors_and_the_csv_export_name_a_wrong_argument():
    from bff_jax import pretrained
    from bff_jax.io.model_file import export_csv

    for call, message in (
        (lambda: pretrained.load(None), "name: a prior set's name"),
        (lambda: pretrained.load("general").checkpoint("0.8"), "resolution: a number of metres per pixel"),
        (lambda: pretrained.choose_default({}), "sets: no prior set to choose a default from"),
        (lambda: export_csv(None, "x.csv"), "export_csv: model: a Model"),
    ):
        with pytest.raises(ValueError, match=message):
            call()


def test_prediction_tables_and_filters_name_a_wrong_argument():
    from bff_jax.predict.scores import kept
    from bff_jax.predict.scores import markdown_table as prediction_table

    row = {"pairs": 3, "ade_mean": 0.1, "fde_mean": 0.2}
    for call, message in (
        (lambda: prediction_table({"a": {1.0: {}}}), "every row needs ade_mean, fde_mean, pairs"),
        (lambda: prediction_table({"a": {1.0: row}, "b": {2.0: row}}), "method 'b' has other horizons than 'a'"),
        (lambda: prediction_table({"a": {"1": row}}), "horizons are seconds"),
        (lambda: prediction_table({"a": {1.0: row | {"fde_mean": "x"}}}), "its rows. pairs and errors must be numbers"),
        (lambda: prediction_table({"a": {True: row}}), "horizons are seconds"),
        (lambda: prediction_table({"a": {1.0: row | {"ade_mean": -1.0}}}), "pairs and errors are >= 0"),
        (lambda: prediction_table({}), "table: summary_table's dict with one or more methods"),
        (lambda: kept(np.arange(5.0), np.arange(20.0), np.arange(5.0), 3, 0.5), "time, x, y: one person's rows"),
    ):
        with pytest.raises(ValueError, match=message):
            call()
    assert "| a | 0.10 / 0.20 |" in prediction_table({"a": {1.0: row}})
    assert "| a\\|b | 0.10 / 0.20 |" in prediction_table({"a|b": {1.0: row}})  # a method's | is escaped


def test_figures_name_a_model_off_their_grid_and_a_malformed_history():
    from matplotlib.figure import Figure

    from bff_jax.plots import directions_figure, draw_arrows, loss_figure

    grid, p8 = Grid((0.0, 0.0), 1.0, (2, 2)), np.full((2, 2, 8), 1 / 8)
    ax = Figure().subplots()
    for call, message in (
        (lambda: draw_arrows(ax, p8[:1], grid), r"draw_arrows: model of shape \(1, 2, 8\) is not"),
        (lambda: draw_arrows(ax, p8, grid, box="abcd"), "box: must be real numbers"),
        (lambda: directions_figure(np.full(8, 1 / 8), grid), r"directions_figure: model of shape \(8,\)"),
        (lambda: loss_figure([{"x": 1}]), "history: one mapping per epoch with epoch, train_loss, val_loss"),
    ):
        with pytest.raises(ValueError, match=message):
            call()
    assert draw_arrows(ax, p8, grid, box=(0, 0, 1, 1)) == 1


def test_reader_helpers_and_calibration_name_a_wrong_argument(tmp_path):
    from bff_jax.calibration import fit_temper
    from bff_jax.cliff_maps import CliffMap
    from bff_jax.io.atc_hourly import format_hours
    from bff_jax.io.cliff import write_cliff_csv
    from bff_jax.io.datasets import floor_field_grid
    from bff_jax.io.ewap import world_to_image
    from bff_jax.prior.windows import window_scales

    cliff = CliffMap.from_components([[(0.0, 1.0, np.eye(2) * 0.1, 1.0)]], [[0.0, 0.0]])
    cliff = dataclasses.replace(cliff, motion_ratio=np.array(["a"]))
    occupancy = OccupancyMap(np.zeros((4, 4), np.int8), Grid((0.0, 0.0), 0.5, (4, 4)))
    for call, message in (
        (lambda: window_scales(0.4, 0.1, 2), "multiples: whole numbers >= 1"),
        (lambda: format_hours(np.array([9, 10]) > 0), "hours: expected hours of the day"),
        (lambda: format_hours(0), "hours: a list of hours of the day"),
        (lambda: world_to_image(np.zeros((3, 3)), [1.0], [1.0]), "h: the homography is singular"),
        (lambda: world_to_image("h", [1.0], [1.0]), "h: must be real numbers"),
        (lambda: floor_field_grid(occupancy, ("a", 0)), "origin: must be real numbers"),
        (lambda: floor_field_grid(None, (0, 0)), "occupancy: an OccupancyMap"),
        (lambda: fit_temper([[0j, 1, 2]], [0.0, 0.5, 1.0]), "scores: complex numbers are not allowed"),
        (lambda: fit_temper([["a", "b", "c"]], [0.0, 0.5, 1.0]), "scores: must be real numbers"),
        (lambda: write_cliff_csv(cliff, tmp_path / "c.csv"), "cliff: motion_ratio: must be real numbers"),
    ):
        with pytest.raises(ValueError, match=message):
            call()
    assert format_hours(np.array([9, 10, 11, 13])) == "9-11,13"


def test_a_line_of_spaces_in_a_track_file_is_blank(tmp_path):
    from bff_jax.io.tracks import read_curated_csv

    path = tmp_path / "spaces.csv"
    path.write_text("time,person_id,x,y,velocity,motion_angle\n0,1,1,2,1.0,0.5\n  \t\n1,1,2,2,1.0,0.5\n")
    np.testing.assert_array_equal(read_curated_csv(path, "m").time, [0.0, 1.0])
    path.write_text("time,person_id,x,y,velocity,motion_angle\n0,1,1,2,1.0,0.5\n  \n1,1,2,2,1.0,x\n")
    with pytest.raises(ValueError, match=r"spaces\.csv, line 4: non-numeric field 'motion_angle'"):
        read_curated_csv(path, "m")


def test_a_cliff_location_past_the_supported_range_is_named_by_file_and_line(tmp_path):
    from bff_jax.io.cliff import read_cliff

    path = tmp_path / "far.csv"
    path.write_text("1e16,2.5,0.5,1.1,0.2,0.01,0.01,0.3,1,1,0.25\n")
    with pytest.raises(ValueError, match=r"far\.csv: line 1 \(location x 1e\+16, y 2\.5\): the position lies past"):
        read_cliff(path)


def test_python_ints_past_float64_and_int64_are_named():
    from bff_jax.periods import n_periods
    from bff_jax.scores import scores_from_counts

    model, held = np.full((1, 1, 8), 1 / 8), np.ones((1, 1, 8), np.int64)
    for call, message in (
        (lambda: scores_from_counts(model, held, 2**70), "n_observations: must be an int of at most 2"),
        (lambda: sample_sizes(2**64), "n_observations: must be a whole number of observations from 0 to 2"),
        (lambda: fit_alpha(np.full(8, 1 / 8), np.ones(8), sigma=10**400), "sigma: must be a number >= 0.001"),
        (lambda: n_periods(10**400), "period_s: expected a positive number of seconds"),
    ):
        with pytest.raises(ValueError, match=message):
            call()
    with pytest.warns(UserWarning, match="the optimum is the end of the search"):  # uniform counts: alpha infinite
        assert fit_alpha(np.full(8, 1 / 8), np.ones(8), sigma=float("inf")) > 0
    tiny = OccupancyMap(np.zeros((2, 2), np.int8), Grid((0.0, 0.0), 1e-300, (2, 2)))
    assert tiny.crop(-1e10, -1e10, 1e10, 1e10).grid.shape == (2, 2)  # overflowed into an OverflowError


def test_masked_arrays_are_refused_by_name_not_used_with_their_masked_entries():
    from bff_jax.floor_field import transition_counts

    p8 = np.full(8, 1 / 8)
    masked = np.ma.masked_array(np.array([5.0] + [1.0] * 7), mask=[1] + [0] * 7)
    grid = Grid((0.0, 0.0), 1.0, (1, 2))
    for call, message in (
        (lambda: DirichletMap.create(p8, 1e-9, masked), r"counts: a masked array \(1 masked entries\)"),
        (lambda: posterior(p8, masked, 1.0), "counts: a masked array"),
        (lambda: floor_field(masked), "counts: a masked array"),
        (lambda: transition_counts(grid, np.ma.masked_array([0.5, 1.5], mask=[0, 1]), [0.5, 0.5], [0.0, 0.0]), "x: a"),
        (lambda: posterior(p8, np.ma.masked_array(np.ones(8)), 1.0), r"counts: a masked array \(0 masked entries\)"),
    ):
        with pytest.raises(ValueError, match=message):
            call()


def test_network_configs_and_augmentation_name_a_wrong_argument():
    from bff_jax.prior.augment import augment
    from bff_jax.prior.nets import NetConfig

    for call, message in (
        (lambda: NetConfig(dropout="0.2"), "NetConfig: dropout must be a number"),
        (lambda: NetConfig(down_layers=4), "NetConfig: down_layers must be a list or tuple"),
        (lambda: NetConfig(scales=(m for m in (1, 2))), "NetConfig: scales must be a list or tuple"),
        (lambda: NetConfig.from_dict(None), "NetConfig.from_dict: a dict of its fields"),
        (lambda: augment(jax.random.key(0), [[1]], [[1]]), r"augment: windows must be \(B, h, h, channels\)"),
        (lambda: augment(jax.random.key(0), np.zeros((2, 4, 4, 1)), np.zeros((3, 8))), "augment: targets must be"),
    ):
        with pytest.raises(ValueError, match=message):
            call()


def test_the_parallel_helpers_name_a_wrong_argument():
    from bff_jax.parallel import batch_placer, check_divisible, data_mesh, sharded_likelihood_curves

    mesh = data_mesh()
    for call, message in (
        (lambda: sharded_likelihood_curves(None, None, (1,), (1,), [0]), "mesh: a jax Mesh"),
        (lambda: sharded_likelihood_curves(mesh, GRID_23, (1,), (1,), [0]), r"fit: a tuple \(x, y, angles\)"),
        (lambda: check_divisible("3", mesh), "batch: a whole number >= 1"),
        (lambda: batch_placer(mesh, batch="3"), "batch: a whole number >= 1"),
        (lambda: data_mesh([]), "devices: one or more JAX devices"),
        (lambda: data_mesh(3), "devices: a list of JAX devices"),
    ):
        with pytest.raises(ValueError, match=message):
            call()


def test_model_files_big_endian_or_of_too_many_bins_and_ids_past_int64(tmp_path):
    from bff_jax.io.model_file import load_model, save_model
    from bff_jax.io.tracks import read_curated_csv

    grid = Grid((0.0, 0.0), 1.0, (1, 2))
    path = save_model(tmp_path / "m.npz", DirichletMap.create(np.full((1, 2, 8), 1 / 8), 5.0), grid, {})
    with np.load(path) as z:
        fields = dict(z)
    np.savez(tmp_path / "big.npz", **(fields | {"prior": fields["prior"].astype(">f4")}))
    np.testing.assert_allclose(load_model(tmp_path / "big.npz").probabilities, 1 / 8)
    wide = {"prior": np.full((1, 2, 1025), 1 / 1025, np.float32), "counts": np.zeros((1, 2, 1025), np.int32)}
    np.savez(tmp_path / "wide.npz", **(fields | wide))
    with pytest.raises(ValueError, match=r"wide\.npz: k = 1025 direction bins, more than the 1024"):
        load_model(tmp_path / "wide.npz")
    ids = tmp_path / "ids.csv"
    ids.write_text("time,person_id,x,y,velocity,motion_angle\n0,9223372036854775808,1,2,1.0,0.5\n")
    with pytest.raises(ValueError, match="person_id 9223372036854775808 is past the 64-bit integer ids"):
        read_curated_csv(ids, "m")


def test_units_sizes_and_times_of_the_wrong_kind_are_named():
    from bff_jax.heldout import split_people
    from bff_jax.io.tracks import read_curated_csv

    fit = (np.array([0.5]), np.array([0.5]), np.array([0.0]))
    grid = Grid((0.0, 0.0), 1.0, (1, 1))
    for call, message in (
        (lambda: read_curated_csv("x.csv", ["m"]), r"length_unit must be one of \['cm', 'm', 'mm'\], got \['m'\]"),
        (lambda: likelihood_curves(grid, fit, fit, ["5"]), "sizes: expected a non-empty 1-D integer array"),
        (lambda: likelihood_curves(grid, fit, fit, None), "sizes: expected a non-empty 1-D integer array"),
        (lambda: split_people(np.array([1, 2]), np.array([0, 1]).astype(complex)), "time: complex numbers"),
    ):
        with pytest.raises(ValueError, match=message):
            call()


def test_list_columns_become_arrays():
    tracks = Tracks([0.0, 1.0], [1, 1], [0.0, 1.0], [0.0, 0.0], [1.0, 1.0], [0.0, 0.0])
    assert isinstance(tracks.x, np.ndarray) and len(tracks[1:]) == 1


def test_ewap_readers_refuse_pipes_folders_and_binary(tmp_path):
    import os

    from bff_jax.io import ewap

    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "binary.txt").write_bytes(b"\xff\xfe\x00\x01")
    for read in (ewap.read_obsmat, ewap.read_homography):
        with pytest.raises(ValueError, match="fifo: is a pipe"):
            read(tmp_path / "fifo")
        with pytest.raises(ValueError, match="is a folder"):
            read(tmp_path)
    with pytest.raises(ValueError, match=r"binary\.txt: not UTF-8 text \(byte 0\): not an obsmat\.txt"):
        ewap.read_obsmat(tmp_path / "binary.txt")
    (tmp_path / "ids.txt").write_text("0 1.5 0 0 0 0 0 0\n")
    with pytest.raises(ValueError, match=r"person id 1\.5 is no whole number"):
        ewap.read_obsmat(tmp_path / "ids.txt")


def test_a_model_file_with_an_encrypted_or_unknown_member_is_named(tmp_path):
    from bff_jax.io.model_file import load_model, save_model

    good = save_model(tmp_path / "m.npz", DirichletMap.create(uniform_prior(shape=(2, 3)), 5.0), GRID_23, {})
    data = bytearray(good.read_bytes())
    central = data.index(b"PK\x01\x02")
    for offset, value, name in ((8, data[central + 8] | 1, "encrypted"), (10, 97, "method")):
        bad = bytearray(data)
        bad[central + offset] = value
        (tmp_path / f"{name}.npz").write_bytes(bytes(bad))
        with pytest.raises(ValueError, match=f"{name}.npz: not a model file"):
            load_model(tmp_path / f"{name}.npz")


def test_a_calibration_that_is_no_json_makes_no_folder(tmp_path):
    from bff_jax.calibration import read_calibration, write_calibration

    with pytest.raises(ValueError, match="fitted: must be strict JSON"):
        write_calibration(tmp_path / "new" / "deep", 0.1, {"how": {1, 2}})
    assert not (tmp_path / "new").exists()
    (tmp_path / "odd" / "calibration.json").mkdir(parents=True)
    with pytest.raises(ValueError, match="is a folder, not a calibration record"):
        read_calibration(tmp_path / "odd")


def test_checkpoints_are_best_or_latest():
    from bff_jax import pretrained
    from bff_jax.prior.inference import load_variables

    with pytest.raises(ValueError, match='which: "best" or "latest", got \'worst\''):
        load_variables(pretrained.load("sim-mall").checkpoint(1.0), which="worst")


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: _calibration().fit_temper([np.zeros(2)], grid=[0.0, 5.0]), r"grid: shares must lie in \[0, 1\]"),
        (lambda: _calibration().fit_blend([np.zeros(1)], grid=[[2.0, 0.0]]), r"grid: shares must lie in \[0, 1\]"),
        (lambda: _calibration().fit_blend([np.zeros(1)], grid=[[0.6, 0.6]]), "add up to more than 1"),
        (lambda: _calibration().blend("x", uniform=0.1), "prior: must be"),
        (lambda: _calibration().blend(np.full(4, np.nan), uniform=0.1), "prior: 4 entries are NaN"),
        (lambda: _calibration().check_weight(np.int64(2)), r"the share must be a number in \[0, 1\]"),
        (lambda: _calibration().write_calibration(None, 0.1, {}), "folder: a file name"),
        (lambda: _calibration().read_calibration(None), "folder: a file name"),
        (lambda: _scores().markdown_table({}, part="median"), 'part: "mean" or "best"'),
        (lambda: _scores().markdown_table("x"), "table: summary_table's dict"),
        (lambda: _scores().kept([0, 1, 2], [0, 1, 2], [0, 0, 0], "a", 0.4), "observe: a whole number"),
        (lambda: _scores().kept([0, 1, 2], [0, 1, 2], [0, 0, 0], -10, 0.4), "observe: a whole number"),
        (lambda: _scores().horizon_errors(-np.ones((1, 1, 2)), np.ones((1, 2), bool), 1), "errors: distances"),
        (lambda: _current_motion(-np.ones((1, 2)), np.zeros((1, 2))), "speed: must be >= 0"),
        (lambda: stream_counts(None, GRID_23, [1]), "chunks: an iterable of Tracks"),
        (lambda: stream_counts(["abc"], GRID_23, [1]), "chunks: each must be a Tracks"),
        (lambda: stream_counts([], None, [1]), "grid: expected a bff_jax.Grid"),
        (lambda: _people().people_per_cell(None, [1], [0.5], [0.5]), "grid: expected a bff_jax.Grid"),
        (lambda: _people().cumulative_people_per_cell(GRID_23, [1], A, A, [1.7]), "sizes: expected"),
        (lambda: atc_hourly.parse_hours_of([float("inf")]), "hours: expected one or more whole hours"),
        (lambda: atc_hourly.parse_hours_of([True]), "hours: expected hours of the day"),
        (lambda: atc_hourly.parse_hours_of(h for h in [1]), "hours: a list of hours"),
        (lambda: write_cliff_csv(_one_location(), None), "path: a file name"),
    ],
)
def test_a_wrong_argument_is_named_in_the_fifth_pass_too(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def _calibration():
    from bff_jax import calibration

    return calibration


def _scores():
    from bff_jax.predict import scores

    return scores


def _current_motion(speed, angle):
    from bff_jax.predict.rollout import current_motion

    return current_motion(speed, angle)


def _people():
    from bff_jax import effective_counts

    return effective_counts


def test_hours_are_formatted_sorted_and_once():
    assert atc_hourly.format_hours([3, 2, 1, 2]) == "1-3" and atc_hourly.format_hours([9, 11]) == "9,11"


def test_a_model_file_with_counts_of_another_shape_is_refused(tmp_path):
    from bff_jax.io.model_file import load_model, save_model

    path = save_model(tmp_path / "m.npz", DirichletMap.create(uniform_prior(shape=(2, 3)), 5.0), GRID_23, {})
    fields = dict(np.load(path)) | {"counts": np.ones(8, np.int32)}
    np.savez(tmp_path / "k.npz", **fields)
    with pytest.raises(ValueError, match=r"k.npz: malformed model file: counts of shape \(8,\) are not one row"):
        load_model(tmp_path / "k.npz")


def test_a_model_of_one_direction_is_no_map_of_dynamics(tmp_path):
    from bff_jax.io.model_file import load_model, save_model

    one = DirichletMap.create(np.ones((2, 3, 1)), 5.0)
    with pytest.raises(ValueError, match="save_model: k = 1 direction bin: a map of dynamics needs 2 or more"):
        save_model(tmp_path / "m.npz", one, GRID_23, {})
    fields = dict(
        np.load(save_model(tmp_path / "m8.npz", DirichletMap.create(uniform_prior(shape=(2, 3)), 5.0), GRID_23, {}))
    )
    np.savez(
        tmp_path / "k1.npz",
        **(fields | {"prior": np.ones((2, 3, 1), np.float32), "counts": np.zeros((2, 3, 1), np.int32)}),
    )
    with pytest.raises(ValueError, match=r"k1.npz: k = 1 direction bin"):
        load_model(tmp_path / "k1.npz")


def test_a_cliff_value_given_twice_is_refused(tmp_path):
    from bff_jax.io.cliff import read_cliff, write_cliff_xml

    path = write_cliff_xml(_one_location(), tmp_path / "c.xml", 1.0)
    text = path.read_text()
    assert read_cliff(path).n_locations == 1 and text.count("<P>") == 1
    (tmp_path / "twice.xml").write_text(text.replace("<P>", "<P>0.5</P>\n<P>", 1))
    with pytest.raises(ValueError, match=r"twice.xml: location 1: <distribution> holds <P> twice"):
        read_cliff(tmp_path / "twice.xml")


def test_cliff_xml_locations_belong_in_locations_and_encodings_are_known(tmp_path):
    from bff_jax.io.cliff import read_cliff, write_cliff_xml

    text = write_cliff_xml(_one_location(), tmp_path / "c.xml", 1.0).read_text()
    (tmp_path / "outside.xml").write_text(
        text.replace("   <locations>\n", "").replace("   </locations>\n", "<locations/>\n")
    )
    with pytest.raises(ValueError, match=r"outside\.xml: location 1 lies outside <locations>"):
        read_cliff(tmp_path / "outside.xml")
    (tmp_path / "bogus.xml").write_text(text.replace('encoding="utf-8"', 'encoding="bogus"'))
    with pytest.raises(ValueError, match=r"bogus\.xml: not well-formed XML"):
        read_cliff(tmp_path / "bogus.xml")


def test_shipped_sets_take_numpy_resolutions_and_skip_unscored_resolutions_when_choosing():
    import jax.numpy as jnp

    from bff_jax import pretrained

    general = pretrained.load("general")
    assert general.checkpoint(np.array(0.8)) == general.checkpoint(jnp.asarray(0.8)) == general.checkpoint(0.8)
    scored = {"scores": {pretrained.SCORE: {"0.4": float("nan")}}, "resolutions": [0.4]}
    other = {"scores": {pretrained.SCORE: {"0.2": 50.0}}, "resolutions": [0.2]}
    assert pretrained.choose_default({"a": scored, "b": other})["set"] == "b"  # NaN is no best, in any order
    assert pretrained.choose_default({"b": other, "a": scored})["set"] == "b"
    with pytest.raises(ValueError, match="sets: a lists no resolutions"):
        pretrained.choose_default({"a": {}})
    with pytest.raises(ValueError, match=f"sets: a: score {pretrained.SCORE} at 1.0: a number, got '5'"):
        pretrained.choose_default({"a": {"resolutions": [1.0], "scores": {pretrained.SCORE: {"1.0": "5"}}}})
    atc = pretrained.load("atc-real")
    unscored = dataclasses.replace(atc, scores={pretrained.SCORE: {"0.4": float("nan"), "0.8": 5.0, "1.0": 3.0}})
    assert unscored.best_resolution() == (0.8, 5.0)  # as choose_default: NaN is no best
    with pytest.raises(ValueError, match="default: a fixed default names its set and resolution"):
        pretrained.default_entry({"a": {"resolutions": [0.4]}}, {"fixed": True, "set": "a"})
