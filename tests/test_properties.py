"""Property-based tests (hypothesis): track files round-trip, and one-character damage is caught or harmless."""

import csv
import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bff_jax import Tracks, iter_curated_csv, read_curated_csv, write_curated_csv

COLUMNS = ("time", "person_id", "x", "y", "velocity", "motion_angle")
NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|[+-]?(nan|inf|infinity)", re.IGNORECASE)
PROPERTY = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@st.composite
def track_tables(draw):
    """Tracks whose values the curated format writes exactly (its decimals), in metres."""
    n = draw(st.integers(1, 40))
    ints = lambda lo, hi: np.array(draw(st.lists(st.integers(lo, hi), min_size=n, max_size=n)))
    return Tracks(
        time=ints(0, 10**6) / 100,
        person_id=ints(0, 10**6),
        x=ints(-(10**7), 10**7) / 1000,
        y=ints(-(10**7), 10**7) / 1000,
        velocity=ints(0, 5000) / 1000,
        motion_angle=ints(-62831, 62831) / 10**4,
    )


@PROPERTY
@given(tracks=track_tables(), gz=st.booleans(), chunk_bytes=st.sampled_from([64, 300, 1 << 24]))
def test_written_tracks_read_back_the_same(tmp_path, tracks, gz, chunk_bytes):
    path = write_curated_csv(tracks, tmp_path / ("t.csv.gz" if gz else "t.csv"), length_unit="m")
    read = Tracks.concatenate(list(iter_curated_csv(path, "m", chunk_bytes=chunk_bytes, min_speed=0)))
    for name in COLUMNS:
        np.testing.assert_array_equal(getattr(read, name), getattr(tracks, name), err_msg=name)
    assert read.n_dropped == 0


def reference_read(text: str):
    """A plain per-line reader with the curated format's rules; ValueError where a file is not valid."""
    lines = text.split("\n")
    names = [c.strip() for c in next(csv.reader([lines[0].removeprefix("\ufeff")]), [])]
    if any(c not in names for c in COLUMNS):
        raise ValueError("header")
    rows = []
    for line in lines[1:]:
        if not line.strip():
            continue
        fields = next(csv.reader([line]))
        if len(fields) != len(names):
            raise ValueError("field count")
        values = {}
        for c in COLUMNS:
            field = fields[names.index(c)].strip()
            if not NUMBER.fullmatch(field):
                raise ValueError("number")
            values[c] = float(field)
        pid = values["person_id"]
        if not (math.isfinite(pid) and pid == round(pid)):
            raise ValueError("person id")
        if math.isfinite(values["motion_angle"]) and abs(values["motion_angle"]) > 2 * math.pi + 1e-3:
            raise ValueError("angle")
        if values["velocity"] < 0 or math.isinf(values["velocity"]):
            raise ValueError("speed")
        if all(math.isfinite(values[c]) for c in ("x", "y", "motion_angle")):
            rows.append([values[c] for c in COLUMNS])
    if not rows:
        raise ValueError("no rows")
    return np.array(rows)


VALID = (
    "time,person_id,x,y,velocity,motion_angle\n"
    "0.00,1,12.500,-3.250,1.200,0.7854\n"
    "0.40,1,12.900,-3.100,1.150,0.5000\n"
    "0.80,27,-4.000,8.125,0.900,-2.3562\n"
)
ALPHABET = "0123456789,.-+eE x\n"


@pytest.mark.filterwarnings("ignore::UserWarning")  # damage may spread positions or make a value infinite (dropped)
@PROPERTY
@given(
    position=st.integers(0, len(VALID) - 1),
    op=st.sampled_from(["replace", "insert", "delete"]),
    char=st.sampled_from(ALPHABET),
)
def test_one_character_of_damage_is_an_error_naming_a_line_or_reads_as_a_plain_reader_reads_it(
    tmp_path, position, op, char
):
    text = {
        "replace": VALID[:position] + char + VALID[position + 1 :],
        "insert": VALID[:position] + char + VALID[position:],
        "delete": VALID[:position] + VALID[position + 1 :],
    }[op]
    path = tmp_path / "damaged.csv"
    path.write_text(text)
    try:
        expected = reference_read(text)
    except ValueError:
        with pytest.raises(ValueError, match=r"line \d+|header|no valid observations|empty file"):
            read_curated_csv(path, "m", min_speed=0)
        return
    tracks = read_curated_csv(path, "m", min_speed=0)
    got = np.column_stack([getattr(tracks, c) for c in COLUMNS])
    np.testing.assert_array_equal(got, expected)


@st.composite
def dirichlet_maps(draw):
    """A random DirichletMap (1 to 3 x 1 to 4 cells, k from 2 to 8, scalar or per-cell alpha) and two count arrays."""
    from bff_jax import DirichletMap

    rows, cols, k = draw(st.integers(1, 3)), draw(st.integers(1, 4)), draw(st.integers(2, 8))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    prior = rng.dirichlet(np.full(k, draw(st.sampled_from([0.1, 1.0, 10.0]))), (rows, cols))
    prior = np.maximum(prior, 1e-6)
    prior /= prior.sum(-1, keepdims=True)
    alpha = draw(st.floats(0.0, 1e4)) if draw(st.booleans()) else rng.uniform(0, 100, (rows, cols))
    high = draw(st.sampled_from([1, 10, 10**6]))
    start, a, b = (rng.integers(0, high, (rows, cols, k)).astype(np.int32) for _ in range(3))
    return DirichletMap.create(prior, alpha, start), a, b


@PROPERTY
@given(case=dirichlet_maps())
def test_two_updates_are_one_update_with_the_sum(case):
    m, a, b = case
    twice, once = m.update(a).update(b), m.update(a + b)
    np.testing.assert_array_equal(twice.counts, once.counts)
    assert twice.counts.dtype == once.counts.dtype
    np.testing.assert_array_equal(twice.prior, once.prior)
    np.testing.assert_array_equal(twice.alpha, once.alpha)
    np.testing.assert_allclose(twice.mean(), once.mean(), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(np.asarray(twice.mean()).sum(-1), 1.0, atol=1e-5)
