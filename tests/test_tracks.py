import gzip
import warnings
from pathlib import Path

import numpy as np
import pytest
from helpers import ON_CI

from bff_jax import (
    iter_curated_csv,
    read_atc_raw_csv,
    read_atc_subsampled,
    read_curated_csv,
    read_kth_csv,
    write_curated_csv,
)
from bff_jax.io.tracks import Tracks, read_headerless_csv

HEADER = "time,person_id,x,y,velocity,motion_angle\n"
SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def curated_rows(rng, n, scale=1000.0):
    t = np.sort(rng.uniform(0, 100, n))
    pid = rng.integers(1, 50, n)
    x = rng.uniform(-40, 40, n) * scale
    y = rng.uniform(-30, 30, n) * scale
    v = rng.uniform(0, 2, n)
    a = rng.uniform(-np.pi, np.pi, n)
    return np.column_stack([t, pid, x, y, v, a])


def write_csv(path, rows, header=HEADER, opener=open):
    with opener(path, "wt") as f:
        f.write(header)
        for r in rows:
            f.write(f"{r[0]:.3f},{int(r[1])},{r[2]:.3f},{r[3]:.3f},{r[4]:.4f},{r[5]:.6f}\n")
    return path


@pytest.mark.parametrize("opener", [open, gzip.open])
def test_curated_mm_plain_and_gzip(tmp_path, rng, opener):
    rows = curated_rows(rng, 300)
    path = write_csv(tmp_path / "atc-1_5.csv", rows, opener=opener)
    tracks = read_atc_subsampled(path, min_speed=0)
    assert len(tracks) == 300 and tracks.n_dropped == 0
    assert tracks.x.dtype == np.float64 and tracks.person_id.dtype == np.int64
    np.testing.assert_allclose(tracks.x, np.round(rows[:, 2], 3) / 1000, atol=1e-9)
    np.testing.assert_allclose(tracks.motion_angle, rows[:, 5], atol=1e-6)
    np.testing.assert_array_equal(tracks.person_id, rows[:, 1])


def test_chunks_preserve_file_order(tmp_path, rng):
    rows = curated_rows(rng, 1000, scale=1.0)
    path = write_csv(tmp_path / "kth.csv", rows)
    chunks = list(iter_curated_csv(path, "m", chunk_bytes=500, min_speed=0))
    assert len(chunks) > 10
    x = np.concatenate([c.x for c in chunks])
    np.testing.assert_allclose(x, np.round(rows[:, 2], 3))
    np.testing.assert_allclose(read_kth_csv(path, min_speed=0).y, np.round(rows[:, 3], 3))


def test_column_order_and_extra_columns(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("motion_angle,x,y,extra,time,person_id,velocity\n0.5,1,2,9,3.0,7,1.2\n\n0.25,4,5,9,3.5,7,1.1")
    t = read_curated_csv(path, "m")
    np.testing.assert_array_equal(t.x, [1, 4])
    np.testing.assert_array_equal(t.motion_angle, [0.5, 0.25])
    np.testing.assert_array_equal(t.person_id, [7, 7])


def test_atc_raw(tmp_path):
    path = tmp_path / "atc.csv"
    path.write_text(
        "1351651349.0,9200,41125,-18575,1206,820,2.0,1.9\n1351651349.1,9200,41100,-18570,1206,800,2.1,1.9\n"
    )
    t = read_atc_raw_csv(path)
    np.testing.assert_allclose(t.x, [41.125, 41.1])
    np.testing.assert_allclose(t.y, [-18.575, -18.570])
    np.testing.assert_allclose(t.velocity, [0.82, 0.8])
    np.testing.assert_allclose(t.motion_angle, [2.0, 2.1])


def test_non_finite_rows_dropped_and_counted(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text(
        HEADER
        + "0,1,1000,2000,1,0.1\n1,1,nan,2000,1,0.1\n2,1,1000,inf,1,0.1\n3,1,1000,2000,1,nan\n4,1,5000,2000,1,0.2\n"
    )
    with pytest.warns(UserWarning, match="dropped 3 rows"):
        t = read_atc_subsampled(path)
    assert len(t) == 2 and t.n_dropped == 3


@pytest.mark.parametrize(
    "body, message",
    [
        (HEADER + "0,1,1,2,1\n", "line 2: expected 6 comma-separated fields, found 5"),
        (HEADER + "0,1,1,2,1,0.5\n0,1,1,2,1,0.5,7\n", "line 3: expected 6"),
        # The right number of commas in the block, but one line too many and the next too few.
        (HEADER + "0,1,1,2,1,0.5\n0,1,1,2,1,0.5,7\n0,1,1,2,1\n", "line 3: expected 6 comma-separated fields, found 7"),
        (HEADER + "0,1,1,2,1\n\n0,1,1,2,1,0.5,7\n", "line 2: expected 6 comma-separated fields, found 5"),
        (HEADER + "0,1,1,2,1,0.5\n0,1,abc,2,1,0.5\n", "line 3: non-numeric field 'x': 'abc'"),
        (HEADER + "0,1,,2,1,0.5\n", "line 2: empty field"),
        # An inner space and an empty field in one block: each is an error, the first one named.
        (
            HEADER + "0.0,1,10 5,2.0,1.0,0.1\n0.2,1,11.0,2.0,1.0,0.1\n0.4,1,12.0,2.0,,0.1\n",
            "line 2: non-numeric field 'x': '10 5'",
        ),
        (HEADER + "0.2,1,11.0,2.0,1.0,0.1\n0.4,1,12.0,2.0,,0.1\n", "line 3: empty field 'velocity'"),
        ("time,person_id,x,velocity,motion_angle\n1,2,3,4,5\n", "lacks column.*y"),
        (HEADER + "0,1,1,2,1,0.5\n\n0,2.7,1,2,1,0.5\n", "line 4: person_id must be a whole number, got 2.7"),
        (HEADER + "0,nan,1,2,1,0.5\n", "line 2: person_id must be a whole number"),
        ("", "empty file"),
        (HEADER, "no valid observations"),
    ],
)
def test_bad_csv(tmp_path, body, message):
    path = tmp_path / "bad.csv"
    path.write_text(body)
    with pytest.raises(ValueError, match=message) as err:
        read_curated_csv(path, "m")
    assert "bad.csv" in str(err.value)


def test_bad_unit_and_missing_file(tmp_path):
    with pytest.raises(ValueError, match="length_unit"):
        read_curated_csv(tmp_path / "x.csv", "feet")
    with pytest.raises(ValueError, match="no such file"):
        read_curated_csv(tmp_path / "x.csv", "m")


def test_unit_warnings(tmp_path, rng):
    metres = write_csv(tmp_path / "m.csv", curated_rows(rng, 50, scale=1.0))
    with pytest.warns(UserWarning, match="larger unit"):
        read_atc_subsampled(metres)  # metres read as millimetres
    mm = write_csv(tmp_path / "mm.csv", curated_rows(rng, 50, scale=1000.0))
    with pytest.warns(UserWarning, match="smaller unit"):
        read_kth_csv(mm)  # millimetres read as metres
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_kth_csv(metres)


def test_errors_name_the_line_across_blocks(tmp_path, rng):
    rows = curated_rows(rng, 400)
    lines = (HEADER + "".join(",".join(f"{v:.3f}" for v in r) + "\n" for r in rows)).splitlines(keepends=True)
    lines[301] = lines[301].replace(",", ",x", 1)  # line 302 of the file
    path = tmp_path / "bad.csv"
    path.write_text("".join(lines))
    with pytest.raises(ValueError, match="line 302: non-numeric field 'person_id'"):
        list(iter_curated_csv(path, "mm", chunk_bytes=1000, min_speed=0))
    ok = write_csv(tmp_path / "ok.csv", rows)
    assert sum(len(c) for c in iter_curated_csv(ok, "mm", chunk_bytes=1000, min_speed=0)) == 400


def test_degrees_are_refused_as_radians_and_read_as_degrees(tmp_path):
    path = tmp_path / "deg.csv"
    path.write_text(HEADER + "0,1,1000,2000,1.0,90\n0.4,1,1000,2100,1.0,6.2832\n")
    with pytest.raises(ValueError, match=r"line 2: motion_angle 90\.0 is not in radians.*angle_unit=\"deg\""):
        read_curated_csv(path, "mm")
    tracks = read_curated_csv(path, "mm", angle_unit="deg")
    np.testing.assert_allclose(tracks.motion_angle, [np.pi / 2, np.deg2rad(6.2832)])
    ok = tmp_path / "rad.csv"
    ok.write_text(HEADER + "0,1,1000,2000,1.0,6.2832\n0.4,1,1000,2100,1.0,-6.2831\n")
    assert len(read_curated_csv(ok, "mm")) == 2  # 2 pi rounded up is still radians
    with pytest.raises(ValueError, match="angle_unit"):
        read_curated_csv(ok, "mm", angle_unit="grad")


def test_spreadsheet_csv_with_bom_quoted_names_and_an_extra_text_column(tmp_path):
    path = tmp_path / "excel.csv"
    path.write_bytes(
        b'\xef\xbb\xbf"time","person_id","x","y","velocity","motion_angle","note"\r\n'
        b'0,1,1.5,2.5,1.0,0.5,walking fast\r\n0.4,1,1.6,2.5,1.0,0.5,"a, b"\r\n'
    )
    tracks = read_curated_csv(path, "m")
    np.testing.assert_allclose(tracks.x, [1.5, 1.6])
    assert tracks.person_id.tolist() == [1, 1]


@pytest.mark.parametrize(
    "start, what", [(b"PK\x03\x04", "zip archive"), (b"BZh91AY", "bzip2"), ("time,x\n".encode("utf-16"), "UTF-16")]
)
def test_other_file_kinds_are_named(tmp_path, start, what):
    path = tmp_path / "odd.csv"
    path.write_bytes(start + b"\x00" * 20)
    with pytest.raises(ValueError, match=f"odd.csv: not a CSV text file but .*{what}"):
        read_curated_csv(path, "m")


@pytest.mark.parametrize(
    "text, message",
    [
        (
            "time,person_id,x,y,velocity,motion_angle\r0,1,2,3,1,0\r",
            r"line 1: a carriage return inside the line.*CR alone",
        ),
        ("time,person_id,x,y,velocity,motion_angle\n0,1,2,3,1,0\n1\r,1,2,3,1,0\n", r"line 3: a carriage return inside"),
        ("time,person_id,x,x,y,velocity,motion_angle\n0,1,2,2,3,1,0\n", "names column.s. x more than once"),
        ('time,person_id,x,y,velocity,motion_angle\n0,1,"2,3,1,0\n', r"t\.csv"),
    ],
)
def test_line_ends_and_headers_that_cannot_be_read(tmp_path, text, message):
    path = tmp_path / "t.csv"
    path.write_bytes(text.encode())
    with pytest.raises(ValueError, match=message):
        read_curated_csv(path, "m")


@pytest.mark.parametrize("size", [3, 200_000])  # one block, and past the longest line a reader takes
def test_lines_ending_in_cr_alone_are_named_by_every_reader(tmp_path, size):
    path = tmp_path / "h.csv"
    path.write_bytes(b"0.0,1,0.5,0.5,1.2,0.1\r" * size)
    for read in (read_headerless_csv, read_atc_raw_csv):
        with pytest.raises(ValueError, match=r"h.csv, line 1: a carriage return inside the line.*CR alone"):
            read(path)


def test_a_folder_is_not_a_track_file(tmp_path):
    with pytest.raises(ValueError, match="is a folder, not a track file"):
        read_curated_csv(tmp_path, "m")


def test_headerless_six_columns_and_standing_rows(tmp_path):
    """The pre-processed ATC/THOR format: no header, metres; rows below min_speed are left out and counted."""
    from bff_jax import read_headerless_csv
    from bff_jax.io.tracks import DEFAULT_MIN_SPEED, detect_format

    rows = "0.0,7,1.5,2.5,1.2,0.5\n0.4,7,2.0,2.5,0.0,0.0\n0.8,7,2.5,2.6,0.05,0.1\n1.2,8,3.0,2.7,nan,0.2\n"
    path = tmp_path / "thor.csv"
    path.write_text(rows)
    assert detect_format(path) == "headerless" and DEFAULT_MIN_SPEED == 0.1
    t = read_headerless_csv(path)
    assert len(t) == 2 and t.n_slow == 2 and t.n_dropped == 0  # NaN velocity (unknown) is kept
    np.testing.assert_array_equal(t.person_id, [7, 8])
    np.testing.assert_allclose(t.x, [1.5, 3.0])
    assert len(read_headerless_csv(path, min_speed=0)) == 4
    (tmp_path / "odd.csv").write_text("0.0,7,1.5,2.5,-0.2,0.5\n")
    with pytest.raises(ValueError, match=r"velocity -0\.2 m/s: the column is a speed"):  # not a signed velocity
        read_headerless_csv(tmp_path / "odd.csv", min_speed=0)
    assert len(read_headerless_csv(path, min_speed=0.01)) == 3
    mm = read_headerless_csv(path, length_unit="mm", min_speed=0)
    np.testing.assert_allclose(mm.velocity[:1], [1.2e-3])  # velocity in the length unit per second, as x and y
    with pytest.raises(ValueError, match="min_speed must be a finite number of m/s >= 0"):
        read_headerless_csv(path, min_speed=-1)
    (tmp_path / "slow.csv").write_text("0.0,7,1.5,2.5,0.0,0.0\n")
    with pytest.raises(ValueError, match=r"no valid observations \(1 rows slower than min_speed"):
        read_headerless_csv(tmp_path / "slow.csv")


def test_detect_format(tmp_path):
    from bff_jax.io.tracks import detect_format

    for text, want in (
        ("\ufefftime,person_id,x,y,velocity,motion_angle\n0,1,2,3,1,0\n", "curated"),
        ("0,1,2,3,1,0\n", "headerless"),
        ("0,1,2000,3000,0,1000,0.5,0.1\n", "atc-raw"),
        ("\n\n0,1,2,3,1,0\n", "headerless"),  # blank lines first: the first row tells
    ):
        (tmp_path / "t.csv").write_text(text, encoding="utf-8")
        assert detect_format(tmp_path / "t.csv") == want, text
    for text, message in (
        ("0,1,2,3\n", r"line 1: 4 numeric fields and no header: expected 6"),
        ("\n0,1,2,3\n", r"line 2: 4 numeric fields"),
        ("\n \n", r"t.csv: blank lines only"),
        ("0\t1\t2\t3\t1\t0\n", r"t.csv, line 1: tab-separated fields; the track readers read comma-separated"),
    ):
        (tmp_path / "t.csv").write_text(text)
        with pytest.raises(ValueError, match=message):
            detect_format(tmp_path / "t.csv")
    for text, message in (
        ("\ntime,person_id,x,y,velocity,motion_angle\n0,1,2,3,1,0\n", r"line 1: blank, where the header must be"),
        ("time\tperson_id\tx\ty\tvelocity\tmotion_angle\n", r"line 1: tab-separated fields"),
    ):
        (tmp_path / "t.csv").write_text(text)
        with pytest.raises(ValueError, match=message):
            read_curated_csv(tmp_path / "t.csv", "m")


@pytest.mark.skipif(not ON_CI and not SHARED.is_dir(), reason="../shared/data (real THOR and ATC files) is not here")
def test_the_real_headerless_files_read_as_their_readmes_say():
    from bff_jax import read_headerless_csv

    thor = read_headerless_csv(SHARED / "thor/thor3_exp-3-run-2.csv", min_speed=0)
    assert len(thor) == 2721 and len(np.unique(thor.person_id)) == 126
    standing = read_headerless_csv(SHARED / "thor/thor3_exp-3-run-2.csv")
    assert standing.n_slow + len(standing) == 2721 and 0.02 < standing.n_slow / 2721 < 0.05  # "about 3 %"
    atc = read_headerless_csv(SHARED / "atc-20121024/hourly/atc-1024-15_test.csv", min_speed=0)
    assert np.abs(atc.motion_angle).max() <= np.pi + 1e-3 and atc.x.min() >= -60 and atc.x.max() <= 80


@pytest.mark.parametrize(("unit", "scale", "tolerance"), [("m", 1.0, 5e-4), ("cm", 0.01, 5e-6), ("mm", 0.001, 5e-4)])
def test_curated_csv_in_every_length_unit_reads_back_in_metres(tmp_path, unit, scale, tolerance):
    rng = np.random.default_rng(3)
    n = 50
    tracks = Tracks(
        np.round(np.sort(rng.uniform(0, 100, n)), 2),
        rng.integers(1, 9, n),
        rng.uniform(-40, 60, n),
        rng.uniform(-5, 30, n),
        rng.uniform(0.5, 2.0, n),
        rng.uniform(0, 6.28, n),
    )
    path = write_curated_csv(tracks, tmp_path / f"t_{unit}.csv.gz", length_unit=unit)
    with gzip.open(path, "rt") as f:
        rows = np.loadtxt(f, delimiter=",", skiprows=1)
    np.testing.assert_allclose(rows[:, 2] * scale, tracks.x, atol=tolerance)  # the file holds the unit asked for
    np.testing.assert_allclose(rows[:, 3] * scale, tracks.y, atol=tolerance)
    back = read_curated_csv(path, unit, min_speed=0.0)
    order = np.lexsort((back.time, back.person_id))
    want = np.lexsort((tracks.time, tracks.person_id))
    np.testing.assert_allclose(back.x[order], tracks.x[want], atol=tolerance)
    np.testing.assert_allclose(back.y[order], tracks.y[want], atol=tolerance)
    np.testing.assert_array_equal(back.person_id[order], tracks.person_id[want])
    np.testing.assert_allclose(back.velocity[order], tracks.velocity[want], rtol=1e-8)


def test_a_speed_just_below_the_filter_stays_below_it_after_a_round_trip(tmp_path):
    slow = Tracks(
        np.array([0.0, 0.4]), np.array([1, 1]), np.zeros(2), np.zeros(2), np.array([0.09999996, 1.2]), np.zeros(2)
    )
    back = read_curated_csv(write_curated_csv(slow, tmp_path / "slow.csv"), "m")  # the default min_speed 0.1
    assert len(back) == 1 and back.n_slow == 1


def test_person_ids_beyond_2_to_53_stay_apart_or_are_refused(tmp_path):
    big = 2**53
    rows = [f"{0.4 * i:.1f},{big + (i % 3)},{0.5 * i},0,1.2,0.0" for i in range(9)]
    path = tmp_path / "ids.csv"
    path.write_text(HEADER + "\n".join(rows) + "\n")
    tracks = read_curated_csv(path, "m")
    assert tracks.person_id.dtype == np.int64
    assert sorted(set(tracks.person_id.tolist())) == [big, big + 1, big + 2]  # float64 would merge big and big + 1
    decimal = tmp_path / "decimal.csv"
    decimal.write_text(HEADER + "0,1.0,0,0,1,0\n0.4," + f"{float(big + 2)}" + ",0,0,1,0\n")
    with pytest.raises(ValueError, match=r"line 3: person_id '9007199254740994\.0' is written as a decimal beyond"):
        read_curated_csv(decimal, "m")
    small = tmp_path / "small.csv"
    small.write_text(HEADER + "0,3.0,0,0,1,0\n0.4,3.0,1,0,1,0\n")
    assert read_curated_csv(small, "m", min_speed=0.0).person_id.tolist() == [3, 3]  # "3.0" is still 3
    written = write_curated_csv(tracks, tmp_path / "again.csv")
    np.testing.assert_array_equal(read_curated_csv(written, "m").person_id, tracks.person_id)  # not via float64


def test_radians_read_as_degrees_are_warned_about(tmp_path):
    rows = [f"{0.4 * i:.1f},1,{0.5 * i},0,1.2,{(0.3 * i) % 6.2:.3f}" for i in range(40)]
    path = tmp_path / "rad.csv"
    path.write_text(HEADER + "\n".join(rows) + "\n")
    with pytest.warns(UserWarning, match=r"all lie within \+-2 pi .* with angle_unit='deg'; are they radians"):
        read_curated_csv(path, "m", angle_unit="deg")
    degrees = tmp_path / "deg.csv"
    degrees.write_text(HEADER + "\n".join(r.rsplit(",", 1)[0] + f",{(9 * i) % 360}" for i, r in enumerate(rows)) + "\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_curated_csv(degrees, "m", angle_unit="deg")


def test_a_file_of_one_endless_line_is_refused_quickly(tmp_path):
    path = tmp_path / "one_line.csv.gz"
    with gzip.open(path, "wb") as f:
        f.write(HEADER.encode() + b"1," * 10_000_000)  # 20 MB, more than a read, and no line end
    with pytest.raises(ValueError, match=r"line 2: more than 1,000,000 bytes without a line end"):
        read_curated_csv(path, "m")


def test_a_negative_speed_is_named_not_called_standing(tmp_path):
    path = tmp_path / "signed.csv"
    path.write_text(HEADER + "0,1,0,0,1.2,0\n0.4,1,0.5,0,-1.5,0\n")
    with pytest.raises(ValueError, match=r"line 3: velocity -1.5 m/s: the column is a speed"):
        read_curated_csv(path, "m")


def test_repeated_rows_are_warned_about_and_infinite_speeds_refused(tmp_path):
    rows = [f"{0.4 * i:.1f},1,{0.5 * i},0,1.2,0.0" for i in range(5)]
    twice = tmp_path / "twice.csv"
    twice.write_text(HEADER + "\n".join(rows + rows[:3]) + "\n")
    with pytest.warns(UserWarning, match="3 rows repeat the person_id and time of an earlier row"):
        assert len(read_curated_csv(twice, "m")) == 8
    inf = tmp_path / "inf.csv"
    inf.write_text(HEADER + "0,1,0,0,inf,0\n")
    with pytest.raises(ValueError, match=r"line 2: velocity inf m/s: the column is a speed"):
        read_curated_csv(inf, "m")
