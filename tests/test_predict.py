"""Sampled futures over a map of dynamics, and their scores."""

import dataclasses
import math

import jax
import numpy as np
import pytest

from bff_jax.cliff_maps import CliffMap, nearest_locations
from bff_jax.errors import InputError
from bff_jax.grid import Grid
from bff_jax.io.maps import OccupancyMap
from bff_jax.io.tracks import Tracks
from bff_jax.predict.rollout import (
    cliff_motion_map,
    concentration_confidence,
    constant_velocity,
    current_motion,
    motion_map,
    rollout,
)
from bff_jax.predict.scores import (
    displacement_errors,
    horizon_errors,
    horizon_steps,
    kept,
    paired_interval,
    prediction_cases,
    summary_table,
)

GRID = Grid((0.0, 0.0), 1.0, (4, 5))
STEPS, SAMPLES, DT = 6, 3, 0.5


def _occupancy(wall_col=None, unknown_rows=()):
    values = np.zeros((16, 20), np.int8)  # 0.25 m pixels over the 4 x 5 m grid
    if wall_col is not None:
        values[:, wall_col] = 100
    for r in unknown_rows:
        values[r] = -1
    return OccupancyMap(values, Grid((0.0, 0.0), 0.25, (16, 20)))


def _random_map(rng, k=8):
    p = rng.dirichlet(np.ones(k), GRID.shape).astype(np.float32)
    p[0, 0] = 0.0  # a cell with no model
    return p


def _grid_draw(p, conf, within, tries):
    """draw(step key, position) -> (drawn headings, has a model, confidence), as a grid map's cell does."""
    k = p.shape[-1]

    def draw(step_key, pos):
        k_bin, k_off = jax.random.split(step_key)
        row, col = math.floor(pos[1]), math.floor(pos[0])
        inside = 0 <= row < GRID.shape[0] and 0 <= col < GRID.shape[1]
        cell = p[min(max(row, 0), 3), min(max(col, 0), 4)]
        has = inside and cell.sum() > 0
        logits = np.log(cell) if has else np.zeros(k)
        bins = np.asarray(jax.random.categorical(k_bin, logits, shape=(tries,)))
        u = np.asarray(jax.random.uniform(k_off, (tries,), minval=-0.5, maxval=0.5))
        drawn = [(b + (off if within == "uniform" else 0.0)) * 2 * math.pi / k for b, off in zip(bins, u)]
        return drawn, has, conf[min(max(row, 0), 3), min(max(col, 0), 4)]

    return draw


def _loop(key, draw, blocked, person_id, start, speed, heading, beta, walls, unmapped="walk"):
    """The rollout for one person at a time, one sample, one step, with the same random draws (`draw`)."""
    checks = 1 if walls == "none" else min(32, max(2, math.ceil(max(speed) * DT / 0.125)))
    out = np.zeros((len(person_id), SAMPLES, STEPS, 2))
    for i, pid in enumerate(person_id):
        person_key = jax.random.fold_in(jax.random.fold_in(key, int(pid) >> 32), int(pid) & 0xFFFFFFFF)
        for s, sample_key in enumerate(jax.random.split(person_key, SAMPLES)):
            pos, theta, halted, ended = np.array(start[i], np.float64), float(heading[i]), False, False
            for n, step_key in enumerate(jax.random.split(sample_key, STEPS)):
                drawn_all, has, confidence = draw(step_key, pos)
                ended = ended or (unmapped == "end" and not has)
                headings = []
                for drawn in drawn_all:
                    d = math.atan2(math.sin(drawn - theta), math.cos(drawn - theta))
                    lam = confidence * math.exp(-beta * d * d)
                    new = math.atan2(
                        lam * math.sin(drawn) + (1 - lam) * math.sin(theta),
                        lam * math.cos(drawn) + (1 - lam) * math.cos(theta),
                    )
                    headings.append(new if has else theta)
                candidates = []
                fan = [sign * j * math.pi / 6 for j in range(1, 7) for sign in (1, -1)][:-1]
                for new in headings + ([theta + f for f in fan] if walls == "resample" else []):
                    moved = pos + speed[i] * DT * np.array([math.cos(new), math.sin(new)])
                    on_way = [pos + (j / checks) * (moved - pos) for j in range(1, checks + 1)]
                    free = not any(blocked(q) for q in on_way) or blocked(pos)
                    candidates.append((new, moved, free))
                free_ones = [c for c in candidates if c[2]]
                if walls == "none":
                    choice = candidates[0]
                elif walls == "stop":
                    choice = candidates[0] if candidates[0][2] else None
                else:
                    choice = free_ones[0] if free_ones else None
                if choice is None:
                    halted = halted or walls == "stop"
                elif not halted:
                    theta, pos = choice[0], choice[1]
                out[i, s, n] = np.nan if ended else pos
    return out


def _rolled(key, mod, ids, start, speed, heading, **settings):
    """The rollout at the loop's sizes and beta 1.5, its shape and dtype checked."""
    got = rollout(key, mod, ids, start, speed, heading, steps=STEPS, samples=SAMPLES, dt=DT, beta=1.5, **settings)
    assert got.shape == (len(ids), SAMPLES, STEPS, 2) and got.dtype == np.float64
    return got


def _blocked_of(occupancy, unknown):
    blocked = occupancy.occupied | (occupancy.unknown & (unknown >= 0.5))

    def at(xy):
        col, row = math.floor(xy[0] / 0.25), math.floor(xy[1] / 0.25)
        return 0 <= row < 16 and 0 <= col < 20 and bool(blocked[row, col])

    return at


@pytest.mark.parametrize(
    ("within", "walls", "unknown", "unmapped"),
    [
        ("uniform", "resample", 1.0, "walk"),
        ("centre", "stop", 0.0, "walk"),
        ("uniform", "none", 1.0, "walk"),
        ("uniform", "resample", 0.0, "end"),
    ],
)
def test_rollout_matches_a_plain_loop_with_the_same_draws(within, walls, unknown, unmapped):
    rng = np.random.default_rng(0)
    p = _random_map(rng)
    if unmapped == "end":
        p[1:3, 2] = 0.0  # no model across the middle: futures that reach it end
    conf = rng.uniform(0, 1, GRID.shape).astype(np.float32)
    occupancy = _occupancy(wall_col=12, unknown_rows=(15,))
    mod = motion_map(p, GRID, occupancy, unknown=unknown, confidence=conf)
    ids = np.array([3, 7, 2**40 + 11])
    start = np.array([[1.2, 1.5], [2.6, 3.7], [0.3, 0.4]])
    speed, heading = np.array([1.0, 0.6, 1.4]), np.array([0.2, 2.0, -1.0])
    key = jax.random.key(4)
    tries = 4 if walls == "resample" else 1
    got = _rolled(key, mod, ids, start, speed, heading, within=within, walls=walls, unmapped=unmapped, tries=tries)
    blocked = _blocked_of(occupancy, unknown)
    want = _loop(key, _grid_draw(p, conf, within, tries), blocked, ids, start, speed, heading, 1.5, walls, unmapped)
    np.testing.assert_allclose(np.asarray(got), want, atol=2e-4)
    if unmapped == "end":
        ended = np.isnan(want).any(-1)
        assert ended.any() and not ended.all()  # some futures end, some run on: the case is exercised
        assert (np.diff(ended.astype(int), axis=-1) >= 0).all()  # an ended future stays ended


def _random_cliff(rng, n=14, m=3):
    """A CLiFF-map over the 4 x 5 m grid: scattered locations with 1 to m components, some with equal
    observation_ratio (ties), one without any weight."""
    xy = rng.uniform([0.2, 0.2], [4.8, 2.8], (n, 2))
    components = []
    for i in range(n):
        count = 0 if i == 3 else int(rng.integers(1, m + 1))
        components.append(
            [
                (rng.uniform(0, 2 * math.pi), 1.0, np.diag([rng.uniform(0.01, 0.3), 0.1]), rng.uniform(0.1, 1))
                for _ in range(count)
            ]
        )
    ratio = rng.choice([0.1, 0.2, 0.4], n)
    return CliffMap.from_components(components, xy, observation_ratio=ratio)


def _cliff_draw(cliff, radius, choose, tries):
    """draw(step key, position) -> (drawn headings, a location within reach, 1) by a scan of every location."""
    weight = np.asarray(cliff.weight)
    kept = np.flatnonzero((weight > 0).any(1))

    def draw(step_key, pos):
        k_comp, k_angle = jax.random.split(step_key)
        near = [i for i in kept if np.sum((cliff.xy[i] - pos) ** 2) < radius**2]
        if not near:
            return [0.0] * tries, False, 1.0
        rank = {i: (cliff.observation_ratio[i] if choose == "observed" else 0.0) for i in near}
        top = max(rank.values())
        best = min((i for i in near if rank[i] == top), key=lambda i: (np.sum((cliff.xy[i] - pos) ** 2), i))
        w = weight[best] / weight[best].sum()
        with np.errstate(divide="ignore"):
            logits = np.where(w > 0, np.log(w), -np.inf)
        comp = np.asarray(jax.random.categorical(k_comp, logits, shape=(tries,)))
        z = np.asarray(jax.random.normal(k_angle, (tries,)))
        sigma = np.sqrt(cliff.cov[best, :, 0, 0])
        return [cliff.angle[best, c] + sigma[c] * zc for c, zc in zip(comp, z)], True, 1.0

    return draw


@pytest.mark.parametrize(
    ("choose", "walls", "unmapped"), [("observed", "none", "end"), ("nearest", "resample", "walk")]
)
def test_the_clients_step_over_locations_matches_a_scan_of_every_location(choose, walls, unmapped):
    rng = np.random.default_rng(5)
    cliff = _random_cliff(rng)
    occupancy = _occupancy(wall_col=12)
    mod = cliff_motion_map(cliff, 0.8, occupancy, unknown=1.0, choose=choose)
    assert (
        mod.candidates.dtype == mod.bucket.dtype == np.int32
        and mod.xy.shape == (13, 2)
        and mod.log_weight.shape == (13, 3)
    )
    ids = np.array([1, 9, 2**33 + 5])
    start = np.array([[1.2, 1.5], [3.6, 2.2], [0.5, 0.5]])
    speed, heading = np.array([1.0, 0.7, 1.2]), np.array([0.2, 2.5, -1.0])
    key = jax.random.key(2)
    tries = 4 if walls == "resample" else 1
    got = _rolled(key, mod, ids, start, speed, heading, walls=walls, unmapped=unmapped, tries=tries)
    draw = _cliff_draw(cliff, 0.8, choose, tries)
    want = _loop(key, draw, _blocked_of(occupancy, 1.0), ids, start, speed, heading, 1.5, walls, unmapped)
    np.testing.assert_allclose(got, want, atol=2e-4)
    if unmapped == "end":
        ended = np.isnan(want).any(-1)
        assert ended.any() and not ended.all()


def test_futures_are_the_same_with_jax_enable_x64():
    rng = np.random.default_rng(8)
    start, speed, heading = np.array([[1.2, 1.5], [3.6, 2.2]]), np.array([1.0, 0.7]), np.array([0.2, 2.5])
    for mod in (motion_map(_random_map(rng), GRID, _occupancy(wall_col=12)), cliff_motion_map(_random_cliff(rng), 0.8)):
        settings = {"walls": "resample", "tries": 4, "within": "uniform"}
        plain = _rolled(jax.random.key(3), mod, [1, 2], start, speed, heading, **settings)
        with jax.enable_x64(True):
            wide = _rolled(jax.random.key(3), mod, [1, 2], start, speed, heading, **settings)
        np.testing.assert_array_equal(wide, plain)


def test_the_location_index_finds_every_location_in_reach_on_a_large_sparse_map():
    rng = np.random.default_rng(6)
    xy = np.concatenate([rng.uniform(0, 3, (40, 2)), [[5000.0, 4000.0]]])  # one far location: coarse index cells
    cliff = CliffMap.from_components([[(0.0, 1.0, np.eye(2) * 0.1, 1.0)]] * len(xy), xy)
    mod = cliff_motion_map(cliff, 0.3)
    assert max(mod.bucket.shape) <= 2048
    points = rng.uniform(-0.5, 3.5, (200, 2)).astype(np.float32)
    cell = float(mod.index_cell)
    home = np.floor((points - np.asarray(mod.index_origin)) / cell).astype(int)
    for p, (c, r) in zip(points, home):
        listed = set(np.asarray(mod.candidates[mod.bucket[r, c]])) - {-1}
        within = {i for i in range(len(xy)) if np.sum((np.asarray(mod.xy[i]) - p) ** 2) < 0.3**2}
        assert within <= listed


def test_the_location_index_of_a_dense_cluster_and_one_far_location_stays_small():
    rng = np.random.default_rng(8)
    xy = np.concatenate([rng.uniform(0, 0.5, (300, 2)), [[1e6, 1e6]]])  # every cluster location in one index cell
    cliff = CliffMap.from_components([[(0.0, 1.0, np.eye(2) * 0.1, 1.0)]] * len(xy), xy)
    mod = cliff_motion_map(cliff, 0.3)
    assert max(mod.bucket.shape) <= 2048 and min(mod.bucket.shape) > 2000 and mod.candidates.shape[1] == 300
    assert mod.candidates.nbytes < 1e6  # a dense (rows, cols, 300) index would take 5 GB
    point = np.asarray(xy[:1] - mod.reference, np.float32)[0]
    r, c = np.floor((point - np.asarray(mod.index_origin)) / float(mod.index_cell)).astype(int)[::-1]
    assert set(np.asarray(mod.candidates[mod.bucket[r, c]])) - {-1} == set(range(300))


def test_the_clients_step_arguments_are_named():
    cliff = _random_cliff(np.random.default_rng(7))
    for kwargs, match in (
        ({"radius": 0.0}, "radius"),
        ({"radius": float("inf")}, "radius"),
        ({"radius": 1.0, "choose": "best"}, "choose"),
        ({"radius": 1.0, "sharpen": 0.0}, "sharpen"),
        ({"radius": 1.0, "unknown": 2.0}, "unknown"),
        ({"radius": 1.0, "occupancy": np.zeros((2, 2))}, "occupancy"),
    ):
        with pytest.raises(InputError, match=match):
            cliff_motion_map(cliff, **kwargs)
    with pytest.raises(InputError, match="cliff"):
        cliff_motion_map(np.zeros((3, 2)), 1.0)
    with pytest.raises(InputError, match="no component has a weight above 0"):
        CliffMap.from_components([[(0.0, 1.0, np.eye(2), 0.0)]], [[0.0, 0.0]])


def test_sharpening_a_mixture_tempers_weights_and_variances():
    cliff = CliffMap.from_components(
        [[(0.0, 1.0, np.diag([0.2, 0.1]), 3.0), (2.0, 1.0, np.diag([0.4, 0.1]), 1.0)]], [[0.0, 0.0]]
    )
    mod = cliff_motion_map(cliff, 1.0, sharpen=2.0)
    np.testing.assert_allclose(np.exp(np.asarray(mod.log_weight[0])), [0.9, 0.1], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(mod.sigma[0]) ** 2, [0.1, 0.2], rtol=1e-6)


def test_without_confidence_or_a_model_a_sample_walks_at_constant_velocity():
    rng = np.random.default_rng(1)
    start, speed, heading = np.array([[1.0, 1.0], [2.5, 2.5]]), np.array([0.5, 0.8]), np.array([0.3, 4.0])
    cv = constant_velocity(start, speed, heading, STEPS, DT)
    assert cv.shape == (2, 1, STEPS, 2)
    np.testing.assert_allclose(
        cv[0, 0, -1], start[0] + STEPS * DT * 0.5 * np.array([np.cos(0.3), np.sin(0.3)]), rtol=1e-6
    )
    for mod in (
        motion_map(_random_map(rng), GRID, confidence=np.zeros(GRID.shape)),
        motion_map(np.zeros((*GRID.shape, 8), np.float32), GRID),
    ):
        got = rollout(jax.random.key(0), mod, np.array([0, 1]), start, speed, heading, steps=STEPS, samples=2, dt=DT)
        np.testing.assert_allclose(np.asarray(got), np.repeat(cv, 2, axis=1), atol=1e-5)


def test_a_sure_map_turns_the_walker_and_walls_are_respected():
    p = np.zeros((*GRID.shape, 8), np.float32)
    p[..., 0] = 1.0  # everyone goes east
    start, speed, north = np.array([[0.5, 2.0]]), np.array([1.0]), np.array([math.pi / 2])
    turned = rollout(
        jax.random.key(0),
        motion_map(p, GRID),
        [0],
        start,
        speed,
        north,
        steps=4,
        samples=1,
        dt=DT,
        beta=0.0,
        within="centre",
    )
    np.testing.assert_allclose(
        np.asarray(turned)[0, 0, :, 0], 0.5 + DT * np.arange(1, 5), atol=1e-5
    )  # due east at once
    walled = motion_map(p, GRID, _occupancy(wall_col=8))  # a wall at x in [2, 2.25)
    args = (jax.random.key(0), walled, [0], start, speed, np.array([0.0]))
    through = rollout(*args, steps=6, samples=1, dt=DT, walls="none", within="centre")
    stopped = rollout(*args, steps=6, samples=1, dt=DT, walls="stop", within="centre")
    assert np.asarray(through)[0, 0, -1, 0] > 3.0
    np.testing.assert_allclose(np.asarray(stopped)[0, 0, :, 0], [1.0, 1.5, 1.5, 1.5, 1.5, 1.5], atol=1e-5)
    in_wall = rollout(
        jax.random.key(0),
        walled,
        [0],
        np.array([[2.1, 2.0]]),
        speed,
        np.array([0.0]),
        steps=2,
        samples=1,
        dt=DT,
        walls="stop",
        within="centre",
    )
    np.testing.assert_allclose(np.asarray(in_wall)[0, 0, :, 0], [2.6, 3.1], atol=1e-5)  # walks out of it


def test_thin_walls_stop_long_steps_and_a_walker_facing_one_turns_away():
    p = np.zeros((*GRID.shape, 8), np.float32)
    p[..., 0] = 1.0  # everyone east, into the wall
    thin = _occupancy(wall_col=9)  # one 0.25 m pixel: x in [2.25, 2.5)
    start, fast = np.array([[1.6, 2.0]]), np.array([2.6])  # a 1.3 m step jumps the pixel at both checked ends
    args = (jax.random.key(1), motion_map(p, GRID, thin), [0], start, fast, np.array([0.0]))
    stopped = rollout(*args, steps=3, samples=1, dt=DT, walls="stop", within="centre")
    np.testing.assert_allclose(np.asarray(stopped)[0, 0, :, 0], 1.6, atol=1e-5)
    uniform = motion_map(np.full((*GRID.shape, 8), 1 / 8, np.float32), GRID, thin)
    around = rollout(
        jax.random.key(1),
        uniform,
        [0],
        np.array([[2.0, 2.0]]),
        np.array([1.0]),
        np.array([0.0]),
        steps=6,
        samples=8,
        dt=DT,
        beta=50.0,
        walls="resample",
    )  # a kernel that barely turns
    assert (np.asarray(around)[0, :, :, 0] < 2.25).all()  # never across
    moved = np.linalg.norm(np.diff(np.asarray(around)[0], axis=1), axis=-1)
    assert (moved > 0.4).mean() > 0.9  # turned along the wall, not frozen facing it


def test_futures_keep_centimetres_in_utm_coordinates():
    origin = (5.0e6, 3.0e5)
    grid = Grid(origin, 1.0, (4, 5))
    mod = motion_map(np.zeros((*grid.shape, 8), np.float32), grid)
    start = np.array([[origin[0] + 1.0, origin[1] + 1.0]])
    got = rollout(jax.random.key(0), mod, [1], start, np.array([1.2]), np.array([0.0]), steps=5, samples=1, dt=0.1)
    np.testing.assert_allclose(np.asarray(got)[0, 0, :, 0] - start[0, 0], 0.12 * np.arange(1, 6), atol=1e-4)


def test_person_ids_that_share_their_low_32_bits_get_their_own_futures():
    rng = np.random.default_rng(7)
    mod = motion_map(_random_map(rng), GRID)
    start, speed, heading = np.full((2, 2), 2.0), np.full(2, 0.8), np.zeros(2)
    got = np.asarray(rollout(jax.random.key(0), mod, [5, 5 + 2**32], start, speed, heading, steps=4, samples=2, dt=DT))
    assert not np.array_equal(got[0], got[1])


def test_unknown_space_blocks_or_lets_a_walker_leave_as_the_scene_says():
    p = np.zeros((*GRID.shape, 8), np.float32)
    p[..., 2] = 1.0  # north, towards the unknown top rows
    occupancy = _occupancy(unknown_rows=(14, 15))
    args = (jax.random.key(0), [0], np.array([[2.5, 2.5]]), np.array([1.0]), np.array([math.pi / 2]))
    kw = dict(steps=6, samples=1, dt=DT, within="centre", walls="stop")
    left = rollout(args[0], motion_map(p, GRID, occupancy, unknown=0.0), *args[1:], **kw)
    kept_in = rollout(args[0], motion_map(p, GRID, occupancy, unknown=1.0), *args[1:], **kw)
    assert np.asarray(left)[0, 0, -1, 1] == pytest.approx(5.5, abs=1e-5)  # off the map, on its way
    assert np.asarray(kept_in)[0, 0, -1, 1] < 3.5


def test_a_persons_futures_do_not_depend_on_who_else_is_predicted():
    rng = np.random.default_rng(2)
    mod = motion_map(_random_map(rng), GRID)
    start, speed, heading = rng.uniform(0.5, 3.5, (3, 2)), np.full(3, 0.7), rng.uniform(0, 6, 3)
    every = rollout(jax.random.key(9), mod, [5, 6, 7], start, speed, heading, steps=STEPS, samples=SAMPLES, dt=DT)
    alone = rollout(
        jax.random.key(9), mod, [6], start[1:2], speed[1:2], heading[1:2], steps=STEPS, samples=SAMPLES, dt=DT
    )
    np.testing.assert_array_equal(np.asarray(every)[1], np.asarray(alone)[0])
    other = rollout(
        jax.random.key(10), mod, [6], start[1:2], speed[1:2], heading[1:2], steps=STEPS, samples=SAMPLES, dt=DT
    )
    assert not np.array_equal(np.asarray(other), np.asarray(alone))


def test_bad_arguments_are_named():
    rng = np.random.default_rng(3)
    p = _random_map(rng)
    with pytest.raises(ValueError, match="probabilities: must be"):
        motion_map(p[:2], GRID)
    with pytest.raises(ValueError, match="each cell must sum to 1"):
        motion_map(p * 2, GRID)
    with pytest.raises(ValueError, match="unknown: a number in"):
        motion_map(p, GRID, unknown=2.0)
    with pytest.raises(ValueError, match="confidence: must be"):
        motion_map(p, GRID, confidence=np.full(GRID.shape, 1.5))
    mod = motion_map(p, GRID)
    one = (jax.random.key(0), mod, [0], np.zeros((1, 2)), np.ones(1), np.zeros(1))
    for kw, match in (
        ({"steps": 0}, "steps: a whole number >= 1"),
        ({"dt": 0.0}, "dt: the step must be positive"),
        ({"within": "edge"}, "within: one of uniform, centre"),
        ({"walls": "bounce"}, "walls: one of none, stop, resample"),
        ({"unmapped": "stop"}, "unmapped: one of walk, end"),
        ({"beta": -1.0}, "beta: a finite number >= 0"),
        ({"steps": 10**8, "dt": 1e5}, "speed, dt, steps: a future would walk 1e\\+13 m"),
        ({"dt": 1e297}, "dt: the step must be positive seconds, at most 1e\\+05"),
        ({"steps": 20, "dt": 1e4}, "futures would reach 2e\\+05 m from the map's origin, past the 1e\\+05 m"),
    ):
        with pytest.raises(ValueError, match=match):
            rollout(*one, **({"steps": 2, "samples": 1, "dt": 0.5} | kw))
    with pytest.raises(ValueError, match=r"start: must be finite with shape \(1, 2\)"):
        rollout(jax.random.key(0), mod, [0], np.zeros((1, 3)), np.ones(1), np.zeros(1), steps=2, samples=1, dt=0.5)
    with pytest.raises(ValueError, match="half: a positive concentration"):
        concentration_confidence(np.ones(3), 0.0)
    np.testing.assert_allclose(concentration_confidence(np.array([0.0, 5.0, 15.0]), 5.0), [0.0, 0.5, 0.75])


def test_what_the_second_adversarial_pass_found_is_computed_right():
    speed, heading = current_motion(np.ones((2, 4)), np.full((2, 4), -1e-17), sigma=0.02)  # weights underflowed
    np.testing.assert_allclose(speed, 1.0)
    assert np.all((heading >= 0) & (heading < 2 * math.pi))
    big = CliffMap.from_components([[(0.0, 1.0, np.eye(2) * 0.1, 1e200), (2.0, 1.0, np.eye(2) * 0.1, 1e200)]], [[0, 0]])
    np.testing.assert_allclose(np.exp(np.asarray(cliff_motion_map(big, 1.0, sharpen=2.0).log_weight[0])), 0.5)
    assert set(horizon_steps([1e-7, 2e-7, 3e-7], 1e-7, 3).values()) == {1, 2, 3}
    wide = CliffMap.from_components([[(0.0, 1.0, np.diag([1e200, 1e200]), 1.0)]], [[0, 0]])  # a uniform spread
    assert np.isfinite(_walked(cliff_motion_map(wide, 5.0))).all()


def _walked(mod, start=(0.4, 0.0)):
    """The heading every future of one slow walker takes on its first step (beta 0: the drawn one)."""
    futures = rollout(
        jax.random.key(0),
        mod,
        np.array([1]),
        np.array([start]),
        np.array([0.01]),
        np.zeros(1),
        steps=1,
        samples=4,
        dt=1.0,
        beta=0.0,
    )
    d = futures[0, :, 0] - np.array(start)
    return np.round(np.arctan2(d[:, 1], d[:, 0]), 3)


def test_the_best_observed_location_is_ranked_in_float64_and_one_without_a_ratio_last():
    sure = np.diag([1e-12, 0.1])
    locations = [[(math.pi / 2, 1.0, sure, 1.0)], [(0.0, 1.0, sure, 1.0)], [(math.pi, 1.0, sure, 1.0)]]
    xy = [[0.0, 0.6], [0.5, 0.0], [0.0, -0.5]]  # north (farther), east (nearest), west
    for ratio, want in (
        ([0.5 + 1e-9, 0.5, np.nan], math.pi / 2),  # ratios apart by 1e-9 still rank; no ratio ranks last
        ([0.5, 0.5, 0.5], 0.0),  # a tie goes to the nearest
        ([np.nan, np.nan, np.nan], 0.0),  # no ratios at all: the nearest
    ):
        cliff = CliffMap.from_components(locations, xy, observation_ratio=ratio)
        assert set(_walked(cliff_motion_map(cliff, 1.0))) == {round(want, 3)}, ratio
    exactly = CliffMap.from_components([[(math.pi / 2, 1.0, sure, 1.0)]], [[1.4, 0.0]])
    assert set(_walked(cliff_motion_map(exactly, 1.0))) == {round(math.pi / 2, 3)}  # at the radius: in reach
    assert nearest_locations(exactly, [0.4], [0.0], 1.0)[0] == 0  # as nearest_locations counts it


def test_a_location_index_too_large_for_memory_is_refused(monkeypatch):
    import bff_jax._system

    cliff = CliffMap.from_components([[(0.0, 1.0, np.eye(2), 1.0)]] * 2, [[0.0, 0.0], [1e4, 1e4]])
    monkeypatch.setattr(bff_jax._system, "available_bytes", lambda: 1e6)
    with pytest.raises(InputError, match=r"the index of 2 locations .* would need about .* a larger radius"):
        cliff_motion_map(cliff, 0.5)


def test_current_motion_weighs_the_latest_rows_most():
    speed = np.array([[1.0, 1.0, 1.0, 3.0]])
    angle = np.array([[0.0, 0.0, 0.0, math.pi / 2]])
    v, heading = current_motion(speed, angle)
    t = np.array([4.0, 3.0, 2.0, 1.0])
    g = np.exp(-(t**2) / 4.5)
    g /= g.sum()
    assert v[0] == pytest.approx((g * speed[0]).sum())
    assert heading[0] == pytest.approx(math.atan2(g[3], g[:3].sum()))
    with pytest.raises(ValueError, match="speed, angle: must both be"):
        current_motion(speed, angle[:, :2])


def _tracks(rows):
    t, pid, x, y, v, a = (np.array(c, float) for c in zip(*rows))
    return Tracks(t, pid.astype(np.int64), x, y, v, a)


def test_cases_keep_walkers_and_interpolate_their_truth():
    walker = [(0.4 * i, 1, 0.5 * i, 0.0, 1.25, 0.0) for i in range(30)]  # 1.25 m/s east, 0.4 s rows
    loiterer = [(0.4 * i, 2, 0.01 * i, 0.0, 0.025, 0.0) for i in range(30)]
    short = [(0.4 * i, 3, 0.5 * i, 1.0, 1.25, 0.0) for i in range(9)]
    unknown = [(0.4 * i, 4, 0.5 * i, 2.0, np.nan if i == 3 else 1.25, 0.0) for i in range(30)]
    cases = prediction_cases(_tracks(walker + loiterer + short + unknown), observe=8, horizon=4.0, dt=0.5)
    assert list(cases.person_id) == [1] and cases.skipped == 3 and cases.unknown_velocity == 1
    assert not kept([0.0, 1.0], [0, 1], [0, 0], 8, 0.4)
    assert cases.t0[0] == pytest.approx(3.2) and np.allclose(cases.start[0], [4.0, 0.0])
    assert cases.speed[0] == pytest.approx(1.25) and cases.heading[0] == pytest.approx(0.0)
    times = 3.2 + 0.5 * np.arange(1, 9)
    np.testing.assert_allclose(cases.truth[0, :, 0], 1.25 * times)
    assert cases.valid.all()  # the track runs to 11.6 s
    late = prediction_cases(_tracks(walker), observe=8, horizon=10.0, dt=0.5)
    assert late.valid[0].sum() == int((11.6 - 3.2) / 0.5) and np.isnan(late.truth[0, -1]).all()
    with pytest.raises(ValueError, match="no person passes the filter"):
        prediction_cases(_tracks(loiterer), observe=8, horizon=4.0, dt=0.5)
    with pytest.raises(ValueError, match=r"horizon: 0\.1 s is shorter than one step"):
        prediction_cases(_tracks(walker), observe=8, horizon=0.1, dt=0.5)
    for column in (0, 2):  # a time or a position that is not a number: no truth can be made of it
        broken = [list(r) for r in walker]
        broken[12][column] = math.nan
        with pytest.raises(ValueError, match=f"tracks: {('time', '', 'x')[column]} holds values that are not finite"):
            prediction_cases(_tracks([tuple(r) for r in broken]), observe=8, horizon=4.0, dt=0.5)


def test_horizon_errors_match_a_loop_and_count_only_pairs_the_truth_reaches():
    rng = np.random.default_rng(5)
    predicted = rng.normal(size=(4, 3, 6, 2))
    truth = rng.normal(size=(4, 6, 2))
    valid = np.ones((4, 6), bool)
    valid[2, 4:] = False
    truth[2, 4:] = np.nan
    errors = displacement_errors(predicted, truth)
    assert errors.shape == (4, 3, 6)
    got = horizon_errors(errors, valid, 5)
    for i in range(4):
        if i == 2:
            assert all(np.isnan(v[i]) for v in got.values())
            continue
        per_sample = [np.mean([np.linalg.norm(predicted[i, s, n] - truth[i, n]) for n in range(5)]) for s in range(3)]
        assert got["ade_mean"][i] == pytest.approx(np.mean(per_sample))
        assert got["ade_best"][i] == pytest.approx(min(per_sample))
        assert got["fde_best"][i] == pytest.approx(
            min(np.linalg.norm(predicted[i, s, 4] - truth[i, 4]) for s in range(3))
        )
    ended = predicted.copy()
    ended[0, 1, 3:] = np.nan  # sample 1 of person 0 ends after step 3; every sample of person 1 after step 2
    ended[1, :, 2:] = np.nan
    short = horizon_errors(displacement_errors(ended, truth), valid, 5)
    running = [np.mean([np.linalg.norm(predicted[0, s, n] - truth[0, n]) for n in range(5)]) for s in (0, 2)]
    assert short["ade_mean"][0] == pytest.approx(np.mean(running))
    assert short["ade_best"][0] == pytest.approx(min(running))
    assert np.isnan(short["ade_mean"][1]) and short["ade_mean"][3] == pytest.approx(got["ade_mean"][3])
    table = summary_table({"all": errors, "ended": displacement_errors(ended, truth)}, valid, {2.5: 5})
    assert table["all"][2.5]["pairs"] == table["ended"][2.5]["pairs"] == 2  # persons 0 and 3: both methods
    assert table["all"][2.5]["ade_mean"] == pytest.approx(np.mean(got["ade_mean"][[0, 3]]))
    far = errors.copy()
    far[3, 0, 1] = np.inf  # a sample past float64's range is infinitely wrong, not ended
    infinite = horizon_errors(far, valid, 5)
    assert infinite["ade_mean"][3] == np.inf
    assert infinite["ade_best"][3] == pytest.approx(min(errors[3, s, :5].mean() for s in (1, 2)))
    assert horizon_steps((1.2, 4.8, 8.0, 10.0, 60.0), 0.4, 30) == {1.2: 3, 4.8: 12, 8.0: 20, 10.0: 25, 12.0: 30}
    assert horizon_steps((1.2, 2.0), 0.5, 6) == {1.0: 2, 2.0: 4, 3.0: 6}
    assert horizon_steps((0.25, 0.35, 0.45), 0.1, 30) == {0.3: 3, 0.4: 4, 0.5: 5, 3.0: 30}  # halves up, past rounding
    assert horizon_steps((1.0,), 0.4, 2) == {0.8: 2}  # the longest horizon always, the asked one rounded
    with pytest.raises(ValueError, match="steps: the horizon must be 1 to 6"):
        horizon_errors(errors, valid, 7)


def test_paired_interval_brackets_the_mean_difference_of_matched_pairs():
    rng = np.random.default_rng(6)
    a = rng.normal(1.0, 0.1, 200)
    b = a - 0.3 + rng.normal(0, 0.05, 200)
    b[:10] = np.nan
    got = paired_interval(a, b, np.random.default_rng(0))
    assert got["pairs"] == 190 and got["low"] < got["mean"] < got["high"]
    assert 0.28 < got["mean"] < 0.32 and got["high"] - got["low"] < 0.03
    assert paired_interval(np.array([np.nan]), np.array([1.0]), np.random.default_rng(0))["pairs"] == 0
    with pytest.raises(ValueError, match="errors beyond"):
        paired_interval(np.array([np.inf, 1.0]), np.array([1.0, 1.0]), np.random.default_rng(0))


def test_scoring_and_rollout_arguments_are_named_not_leaked():
    rng = np.random.default_rng(9)
    errors, valid = rng.random((2, 3, 4)), np.ones((2, 4), bool)
    mod = motion_map(_random_map(rng), GRID)
    one = (np.zeros((1, 2)) + 1.5, np.ones(1), np.zeros(1))
    for call, match in (
        (lambda: horizon_steps([1.0], 0.0, 12), "dt: a number of seconds >= 1e-9"),
        (lambda: horizon_steps([float("inf")], 0.4, 12), "horizons: a sequence of positive seconds"),
        (lambda: horizon_errors(errors, valid, 1.5), "steps: a whole number"),
        (lambda: paired_interval(np.ones(3), np.zeros(3), None), "rng: a numpy Generator"),
        (lambda: paired_interval(np.ones(3), np.zeros(3), rng, resamples=0), "resamples: a whole number"),
        (lambda: paired_interval(np.ones(3), np.zeros(3), rng, level=2.0), "level: a coverage"),
        (lambda: prediction_cases(None, 2, 2.0, 1.0), "tracks: a bff_jax Tracks"),
        (lambda: rollout(0, mod, [1], *one, steps=2, samples=1, dt=0.5), "key: one PRNG key"),
        (lambda: rollout(jax.random.split(jax.random.key(0)), mod, [1], *one, steps=2, samples=1, dt=0.5), "key: one"),
        (lambda: rollout(jax.random.key(0), None, [1], *one, steps=2, samples=1, dt=0.5), "mod: a MotionMap"),
        (lambda: rollout(jax.random.key(0), mod, [1], *one, steps=10**6, samples=10**6, dt=0.5), "would need about"),
        (lambda: constant_velocity(*one, "2", 0.5), "steps: a whole number"),
        (lambda: constant_velocity(*one, 2, float("nan")), "dt: the step must be positive seconds"),
        (lambda: constant_velocity(one[0], one[1], np.array([1j]), 2, 0.5), "heading: complex numbers"),
        (lambda: constant_velocity(one[0], np.array([1e300]), one[2], 2, 0.5), "speed: must be from 0 to 1000"),
        (lambda: rollout(jax.random.key(0), mod, [1], *one, steps=2, samples=1, dt=0.5, beta=1e39), "beta: a finite"),
        (lambda: rollout(jax.random.key(0), mod, [1], [[1e300, 0.0]], *one[1:], steps=2, samples=1, dt=0.5), "start"),
        (lambda: rollout(jax.random.key(0), mod, [1], *one, steps=2, samples=1, dt=10**400), "beyond float64"),
        (lambda: current_motion(np.ones((1, 3)), np.zeros((1, 3)), sigma=0), "sigma: a number of rows from 0.001"),
        (lambda: current_motion(np.ones((1, 3)), [["a", "b", "c"]]), "angle: must be real numbers"),
        (lambda: displacement_errors(np.zeros((1, 1, 2, 3)), np.zeros((1, 2, 3))), "predicted .people, samples"),
        (lambda: horizon_errors(errors, valid.astype(str), 2), "valid: a bool array"),
        (lambda: paired_interval(np.array([1e300]), np.zeros(1), rng), "errors beyond 1e"),
    ):
        with pytest.raises(ValueError, match=match):
            call()
    assert rollout(jax.random.PRNGKey(0), mod, [1], *one, steps=2, samples=1, dt=np.float32(0.5)).shape == (1, 1, 2, 2)


def test_cases_refuse_odd_rows_and_ids_and_do_not_depend_on_row_order():
    walker = [(0.4 * i, 1, 0.5 * i, 0.0, 1.25, 0.0) for i in range(12)]
    tracks = _tracks(walker)
    for people, message in ((np.array([True]), "people: must be real numbers"), ([1.5], "people: a 1-D array")):
        with pytest.raises(ValueError, match=message):
            prediction_cases(tracks, 4, 2.0, 0.4, people=people)
    for field, value, message in (
        ("motion_angle", np.nan, "tracks: motion_angle holds values that are not finite"),
        ("velocity", -1.0, "tracks: 1 rows have a negative velocity"),
    ):
        column = getattr(tracks, field).copy()
        column[2] = value
        with pytest.raises(ValueError, match=message):
            prediction_cases(dataclasses.replace(tracks, **{field: column}), 4, 2.0, 0.4)
    twice = walker + [(2.0, 1, 999.0, 999.0, 1.25, 0.0)]  # a second row at t = 2.0, far away
    one, other = (prediction_cases(_tracks(rows), 4, 2.0, 0.4) for rows in (twice, twice[::-1]))
    np.testing.assert_array_equal(one.truth, other.truth)
