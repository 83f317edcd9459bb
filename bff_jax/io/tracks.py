"""People tracks as columns: the ATC raw CSV and the curated BFF CSV, streamed."""

from __future__ import annotations

import csv
import dataclasses
import gzip
import io
import itertools
import math
import re
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from bff_jax._checks import check_real, whole
from bff_jax._files import as_path, atomic_path, regular_file
from bff_jax.defaults import ANGLE_UNITS as ANGLE_UNITS
from bff_jax.defaults import DEFAULT_MIN_SPEED as DEFAULT_MIN_SPEED
from bff_jax.defaults import LENGTH_UNITS as LENGTH_UNITS
from bff_jax.defaults import TRACK_FORMATS as TRACK_FORMATS
from bff_jax.defaults import AngleUnit as AngleUnit
from bff_jax.defaults import LengthUnit as LengthUnit
from bff_jax.defaults import TrackFormat as TrackFormat
from bff_jax.errors import FormatError

CURATED_COLUMNS = ("time", "person_id", "x", "y", "velocity", "motion_angle")
ATC_RAW_COLUMNS = ("time", "person_id", "x", "y", "z", "velocity", "motion_angle", "facing_angle")
MAX_RADIANS = 2 * np.pi + 1e-3  # angles written to 3 or 4 decimals may round just past 2 pi
DEFAULT_CHUNK_BYTES = 1 << 24

# Spans that no pedestrian dataset has in the stated unit: a hint of the wrong unit.
_MAX_PLAUSIBLE_SPAN_M = 20_000.0
_MIN_PLAUSIBLE_SPAN_M = 0.5
_MIN_ROWS_FOR_SPAN_CHECK = 20


@dataclasses.dataclass(frozen=True)
class Tracks:
    """Observations of people as columns (structure of arrays), each (n,).

    Attributes:
      time: seconds.
      person_id: int64 track id.
      x, y: metres.
      velocity: m/s (NaN where the source has none).
      motion_angle: radians, counter-clockwise from +x.
      n_dropped: rows the reader dropped for a non-finite time, x, y or motion angle.
      n_slow: rows the reader dropped for a velocity below its `min_speed`
        (standing people: their motion angle is no direction).
    """

    time: np.ndarray
    person_id: np.ndarray
    x: np.ndarray
    y: np.ndarray
    velocity: np.ndarray
    motion_angle: np.ndarray
    n_dropped: int = 0
    n_slow: int = 0

    def __post_init__(self):
        for field in _ARRAY_FIELDS:
            check_real(getattr(self, field), f"Tracks: {field}")
            column = np.asarray(getattr(self, field))
            if column.dtype == bool or not (
                np.issubdtype(column.dtype, np.integer) or np.issubdtype(column.dtype, np.floating)
            ):
                raise FormatError(f"Tracks: {field} must be real numbers, got {column.dtype}")
            object.__setattr__(self, field, column)  # lists become arrays: every reader of a column indexes it
        lengths = {f: np.shape(getattr(self, f)) for f in _ARRAY_FIELDS}
        if len(set(lengths.values())) != 1 or len(next(iter(lengths.values()))) != 1:
            raise FormatError(f"Tracks: the columns must be 1-D of one length, got shapes {lengths}")
        if not np.issubdtype(np.asarray(self.person_id).dtype, np.integer):
            raise FormatError(f"Tracks: person_id must be integers, got {np.asarray(self.person_id).dtype}")
        for name in ("n_dropped", "n_slow"):
            if not whole(getattr(self, name), 0):
                raise FormatError(
                    f"Tracks: {name} must be a whole number of rows >= 0, got {getattr(self, name)!r:.60}"
                )

    def __len__(self) -> int:
        return int(self.x.shape[0])

    def __getitem__(self, index) -> Tracks:
        """Rows selected by a slice, index array or bool mask."""
        if np.ndim(index) == 0 and not isinstance(index, slice):
            raise FormatError(f"Tracks: rows are selected by a slice, index array or mask, not {index!r:.40}")
        cols = {f: getattr(self, f)[index] for f in _ARRAY_FIELDS}
        return Tracks(**cols, n_dropped=self.n_dropped, n_slow=self.n_slow)

    @staticmethod
    def concatenate(parts: list[Tracks]) -> Tracks:
        parts = list(parts) if isinstance(parts, (list, tuple)) else parts
        if not isinstance(parts, list) or not all(isinstance(p, Tracks) for p in parts):
            raise FormatError("Tracks.concatenate: parts must be a list of Tracks")
        if not parts:
            raise FormatError("Tracks.concatenate: no parts")
        cols = {f: np.concatenate([getattr(p, f) for p in parts]) for f in _ARRAY_FIELDS}
        dropped, slow = (sum(int(getattr(p, n)) for p in parts) for n in ("n_dropped", "n_slow"))  # no int8 sums
        return Tracks(**cols, n_dropped=dropped, n_slow=slow)


_ARRAY_FIELDS = ("time", "person_id", "x", "y", "velocity", "motion_angle")


def _pyarrow():
    """pyarrow and pyarrow.csv, imported on the first read so that `import bff_jax` stays light."""
    import pyarrow
    import pyarrow.csv

    return pyarrow, pyarrow.csv


# Files that are not (gzip-compressed) UTF-8 or ASCII text, told by their first bytes.
_NOT_TEXT = {
    b"PK\x03\x04": "a zip archive: unpack it first",
    b"BZh": "bzip2-compressed: decompress it (or gzip it, which is read directly)",
    b"\xfd7zXZ": "xz-compressed: decompress it (or gzip it, which is read directly)",
    b"\xff\xfe": 'UTF-16 text: save it as UTF-8 ("CSV UTF-8" in spreadsheet programs)',
    b"\xfe\xff": 'UTF-16 text: save it as UTF-8 ("CSV UTF-8" in spreadsheet programs)',
}
_UTF8_BOM = b"\xef\xbb\xbf"
MAX_LINE_BYTES = 1_000_000  # a track row is under 200 bytes; a longer "line" is some other file


def _open_binary(path: Path):
    """A binary stream of the file's text, inflated when it starts with the gzip magic bytes."""
    with open(path, "rb") as probe:
        magic = probe.read(4)
    for start, what in _NOT_TEXT.items():
        if magic.startswith(start):
            raise FormatError(f"{path}: not a CSV text file but {what}")
    pa, _ = _pyarrow()
    return pa.input_stream(str(path), compression="gzip" if magic[:2] == b"\x1f\x8b" else None)


def _iter_text_blocks(path: Path, chunk_bytes: int) -> Iterator[tuple[int, bytes]]:
    """Yield (first line number, block of whole lines) from a plain or gzip file."""
    line_no = 1
    tail: list[bytes] = []  # the unfinished line, in pieces (never rescanned)
    pending = 0
    with _open_binary(path) as f:
        while True:
            chunk = f.read(chunk_bytes)
            if not chunk:
                break
            if line_no == 1 and not tail and chunk.startswith(b"\x1f\x8b"):
                raise FormatError(f"{path}: gzip-compressed twice: decompress it once (gunzip)")
            cut = chunk.rfind(b"\n") + 1
            if line_no == 1 and not tail:
                _check_line_ends(path, chunk)
            if cut == 0:
                tail.append(chunk)
                pending += len(chunk)
                if pending > MAX_LINE_BYTES:
                    raise FormatError(
                        f"{path}, line {line_no}: more than {MAX_LINE_BYTES:,} bytes without a line end: "
                        "not a track CSV"
                    )
                continue
            block = b"".join([*tail, chunk[:cut]])
            tail, pending = [chunk[cut:]], len(chunk) - cut
            yield line_no, block
            line_no += block.count(b"\n")
    rest = b"".join(tail)
    if rest.strip():
        yield line_no, rest + b"\n"


def _check_separator(path: Path, number: int, line: str) -> None:
    """FormatError for a line of tab-separated fields: the readers split at commas."""
    if "\t" in line and "," not in line:
        raise FormatError(f"{path}, line {number}: tab-separated fields; the track readers read comma-separated ones")


def _check_line_ends(path: Path, start: bytes) -> None:
    """FormatError for a file whose lines end with CR alone (classic Mac OS): one line to every reader here."""
    first = start.split(b"\n", 1)[0].rstrip(b"\r")
    if b"\r" in first:
        raise FormatError(
            f"{path}, line 1: a carriage return inside the line: the file's lines end with CR alone "
            "(classic Mac OS); convert its line ends to LF or CRLF"
        )


# pyarrow trims spaces around numbers and reads nan and inf; only an empty field is missing.
_CONVERT = {"null_values": [""], "strings_can_be_null": False, "quoted_strings_can_be_null": False}
_NUMBER = re.compile(rb"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|[+-]?(nan|inf|infinity)", re.IGNORECASE)
_BLANK = re.compile(rb"(?m)^[ \t]+(?=\r?$)")
_DECIMAL = r"(?i)^[+-]?((\d+\.?\d*|\.\d+)(e[+-]?\d+)?|nan|inf|infinity)$"  # as _NUMBER: no hex


def _parse_block(path: Path, first_line: int, block: bytes, names: list[str], wanted: tuple[str, ...]) -> dict:
    """The `wanted` columns, float64 (rows,) each, of a block of comma-separated lines with `names` as fields.

    Blank lines are skipped; any other line must have len(names) fields, and
    the wanted ones must be numbers. Parsed by pyarrow on all cores.
    """
    pa, pcsv = _pyarrow()
    block = _BLANK.sub(b"", block)  # a line of spaces is blank too (pyarrow skips only empty ones); lines stay
    types = {c: pa.float64() for c in wanted} | {"person_id": pa.string()}  # ids as text: int64 is exact, float64 not
    try:
        table = pcsv.read_csv(
            pa.BufferReader(block),
            read_options=pcsv.ReadOptions(column_names=names, use_threads=True),
            convert_options=pcsv.ConvertOptions(column_types=types, include_columns=list(wanted), **_CONVERT),
        )
    except pa.ArrowInvalid as err:
        _raise_bad_line(path, first_line, block, names, wanted, str(err))
    if any(table.column(c).null_count for c in wanted):
        _raise_bad_line(path, first_line, block, names, wanted, "an empty field")
    cols = {c: table.column(c).to_numpy() for c in wanted if c != "person_id"}
    cols["person_id"] = _person_ids(path, first_line, block, names, wanted, table.column("person_id"))
    return cols


def _person_ids(path: Path, first_line: int, block: bytes, names, wanted, text) -> np.ndarray:
    """(rows,) int64 ids from their text: digits exactly; decimals ("3.0") only while a float64 holds them."""
    import pyarrow.compute as pc

    pa, _ = _pyarrow()
    text = pc.utf8_trim_whitespace(text)
    if not pc.all(pc.match_substring_regex(text, _DECIMAL)).as_py():  # pyarrow's cast would read 0x10 as 16
        _raise_bad_line(path, first_line, block, names, wanted, "a person_id that is no decimal number")
    try:
        return pc.cast(text, pa.int64()).to_numpy()
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
        pass
    try:
        pid = pc.cast(text, pa.float64()).to_numpy()
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
        _raise_bad_line(path, first_line, block, names, wanted, "a person_id that is no number")
    whole = np.isfinite(pid) & (pid == np.round(pid))
    exact = whole & (np.abs(pid) < 2.0**53)
    if not exact.all():
        row = int(np.argmin(exact))
        line = _line_of_row(first_line, block, row)
        if not whole[row]:
            raise FormatError(f"{path}, line {line}: person_id must be a whole number, got {text[row].as_py()}")
        if re.fullmatch(r"[+-]?\d+", text[row].as_py()):
            raise FormatError(f"{path}, line {line}: person_id {text[row].as_py()} is past the 64-bit integer ids")
        raise FormatError(
            f"{path}, line {line}: person_id {text[row].as_py()!r} is written as a decimal beyond 2^53, where "
            "decimals cannot tell ids apart: write ids that large as digits only"
        )
    return pid.astype(np.int64)


def _line_of_row(first_line: int, block: bytes, row: int) -> int:
    """The file line of the row-th non-blank line of a block."""
    seen = -1
    for offset, line in enumerate(block.split(b"\n")):
        seen += bool(line.strip())
        if seen == row:
            return first_line + offset
    return first_line


def _raise_bad_line(path: Path, first_line: int, block: bytes, names: list[str], wanted: tuple[str, ...], why: str):
    """Find the first malformed line of a block (the slow path, for the error message only) and raise."""
    index = [names.index(c) for c in wanted]
    for offset, line in enumerate(block.split(b"\n")):
        line = line.rstrip(b"\r")
        if not line.strip():
            continue
        where = f"{path}, line {first_line + offset}"
        if b"\r" in line:
            raise FormatError(f"{where}: a carriage return inside the line: {line[:120]!r}")
        fields = _split(where, line.decode(errors="replace"))
        if len(fields) != len(names):
            raise FormatError(
                f"{where}: expected {len(names)} comma-separated fields, found {len(fields)}: {line[:120]!r}"
            )
        for i in index:
            field = fields[i].strip()
            if not field:
                raise FormatError(f"{where}: empty field {names[i]!r} in {line[:120]!r}")
            if not _NUMBER.fullmatch(field.encode()):
                raise FormatError(f"{where}: non-numeric field {names[i]!r}: {field[:60]!r}")
    raise FormatError(f"{path}: cannot parse the lines from {first_line}: {why}")


def _check_unit(length_unit: LengthUnit) -> float:
    if not isinstance(length_unit, str) or length_unit not in LENGTH_UNITS:
        raise FormatError(f"length_unit must be one of {sorted(LENGTH_UNITS)}, got {length_unit!r}")
    return LENGTH_UNITS[length_unit]


def _warn_if_implausible(path: Path, tracks: Tracks, length_unit: LengthUnit):
    if len(tracks) < 2:
        return
    with np.errstate(over="ignore"):  # -1e308 to 1e308: a span past float64, still a span to warn about
        span = max(np.ptp(tracks.x), np.ptp(tracks.y))
    if span > _MAX_PLAUSIBLE_SPAN_M:
        size = f"{span:.4g} m" if np.isfinite(span) else "more than 1e308 m"
        warnings.warn(
            f"{path}: positions span {size} with length_unit={length_unit!r}; "
            "are the coordinates in a smaller unit (e.g. millimetres)?",
            stacklevel=3,
        )
    elif span < _MIN_PLAUSIBLE_SPAN_M and len(tracks) >= _MIN_ROWS_FOR_SPAN_CHECK:
        warnings.warn(
            f"{path}: positions span only {span:.3g} m with length_unit={length_unit!r}; "
            "are the coordinates in a larger unit (e.g. metres)?",
            stacklevel=3,
        )


def _repeated_rows(tracks: Tracks) -> int:
    """Rows whose (person_id, time) an earlier row already has."""
    if len(tracks) < 2:
        return 0
    order = np.lexsort((tracks.time, tracks.person_id))
    pid, t = tracks.person_id[order], tracks.time[order]
    return int(np.count_nonzero((pid[1:] == pid[:-1]) & (t[1:] == t[:-1])))


def _finite_rows(cols: dict) -> tuple[dict, int]:
    ok = np.isfinite(cols["x"]) & np.isfinite(cols["y"]) & np.isfinite(cols["motion_angle"]) & np.isfinite(cols["time"])
    n_bad = int(ok.size - ok.sum())
    if n_bad:
        cols = {name: v[ok] for name, v in cols.items()}
    return cols, n_bad


def _split(where: str, line: str) -> list[str]:
    """The comma-separated fields of one line, or ValueError naming the line."""
    try:
        return next(csv.reader([line]), [])
    except csv.Error as err:
        raise FormatError(f"{where}: {err}") from None


def _header_columns(path: Path, first_line: bytes) -> list[str]:
    """The column names of a header line; a UTF-8 byte-order mark and quotes around names are fine."""
    text = first_line.removeprefix(_UTF8_BOM).decode(errors="replace").strip()
    if not text:
        raise FormatError(f"{path}, line 1: blank, where the header must be (the curated format's first line)")
    _check_separator(path, 1, text)
    names = [c.strip() for c in _split(f"{path}, line 1", text)]
    twice = sorted({c for c in CURATED_COLUMNS if names.count(c) > 1})
    if twice:
        raise FormatError(f"{path}: header names column(s) {', '.join(twice)} more than once")
    missing = [c for c in CURATED_COLUMNS if c not in names]
    if missing:
        raise FormatError(
            f"{path}: header {','.join(names)!r} lacks column(s) {', '.join(missing)}; "
            f"expected {','.join(CURATED_COLUMNS)}"
        )
    return names


def iter_curated_csv(
    path: str | Path,
    length_unit: LengthUnit,
    chunk_bytes: int = DEFAULT_CHUNK_BYTES,
    angle_unit: AngleUnit = "rad",
    min_speed: float = DEFAULT_MIN_SPEED,
) -> Iterator[Tracks]:
    """Stream a curated BFF CSV (header `time,person_id,x,y,velocity,motion_angle`).

    Columns may come in any order; extra columns are ignored. x and y are in
    `length_unit` ("mm" in the published ATC subsampled files, "m" in the KTH
    file); velocity is m/s, motion angles in `angle_unit` ("rad": within
    +-2 pi, a larger value is an error pointing to "deg"). Plain or gzip. Rows with
    non-finite time, x, y or motion_angle are dropped and counted in `n_dropped`
    (and warned about), rows with a velocity below `min_speed` m/s (0: keep
    all) in `n_slow`; a NaN velocity (unknown) is kept.

    Yields:
      Tracks of about `chunk_bytes` of text each, in file order.
    """
    return _iter_csv(as_path(path), length_unit, angle_unit, chunk_bytes, min_speed, header=True, scaled=("x", "y"))


def iter_headerless_csv(
    path: str | Path,
    length_unit: LengthUnit = "m",
    chunk_bytes: int = DEFAULT_CHUNK_BYTES,
    angle_unit: AngleUnit = "rad",
    min_speed: float = DEFAULT_MIN_SPEED,
) -> Iterator[Tracks]:
    """Stream a headerless six-column CSV `time,person_id,x,y,velocity,motion_angle` (x, y [length_unit],
    velocity [length_unit/s]): the pre-processed ATC and THOR files of public map-of-dynamics code.

    The same rules as `iter_curated_csv` otherwise.
    """
    return _iter_csv(
        as_path(path),
        length_unit,
        angle_unit,
        chunk_bytes,
        min_speed,
        header=False,
        scaled=("x", "y", "velocity"),
        columns=CURATED_COLUMNS,
    )


def iter_atc_raw_csv(
    path: str | Path,
    length_unit: LengthUnit = "mm",
    chunk_bytes: int = DEFAULT_CHUNK_BYTES,
    angle_unit: AngleUnit = "rad",
    min_speed: float = DEFAULT_MIN_SPEED,
) -> Iterator[Tracks]:
    """Stream an ATC raw CSV: no header, columns time [s], person_id, x, y, z
    [length_unit], velocity [length_unit/s], motion_angle, facing_angle [rad].

    Yields Tracks in file order, x, y in metres and velocity in m/s.
    """
    return _iter_csv(
        as_path(path), length_unit, angle_unit, chunk_bytes, min_speed, header=False, scaled=("x", "y", "velocity")
    )


def check_min_speed(min_speed) -> None:
    """FormatError unless `min_speed` is a finite number of m/s >= 0."""
    if (
        isinstance(min_speed, (bool, np.bool_))
        or not isinstance(min_speed, (int, float, np.integer, np.floating))
        or not 0 <= min_speed < math.inf
    ):
        raise FormatError(f"min_speed must be a finite number of m/s >= 0 (0 keeps every row), got {min_speed!r:.40}")


def _iter_csv(
    path: Path,
    length_unit: LengthUnit,
    angle_unit: AngleUnit,
    chunk_bytes: int,
    min_speed: float,
    header: bool,
    scaled: tuple[str, ...],
    columns: tuple[str, ...] = ATC_RAW_COLUMNS,
) -> Iterator[Tracks]:
    scale = _check_unit(length_unit)
    regular_file(path, "track file")
    if angle_unit not in ANGLE_UNITS:
        raise FormatError(f"angle_unit must be one of {', '.join(ANGLE_UNITS)}, got {angle_unit!r}")
    check_min_speed(min_speed)
    if not whole(chunk_bytes, 1, 2**31):
        raise FormatError(f"chunk_bytes must be a whole number of bytes from 1 to 2^31, got {chunk_bytes!r}")
    return _read_blocks(path, scale, angle_unit, chunk_bytes, float(min_speed), header, scaled, list(columns))


def _read_blocks(
    path: Path,
    scale: float,
    angle_unit: AngleUnit,
    chunk_bytes: int,
    min_speed: float,
    header: bool,
    scaled: tuple[str, ...],
    names: list[str],
) -> Iterator[Tracks]:
    blocks = _chain(_iter_text_blocks(path, chunk_bytes), path)
    if header:
        try:
            first_line_no, first = next(blocks)
        except StopIteration:
            raise FormatError(f"{path}: empty file (expected header {','.join(CURATED_COLUMNS)})") from None
        header_end = first.index(b"\n") + 1
        names = _header_columns(path, first[:header_end])
        blocks = itertools.chain([(first_line_no + 1, first[header_end:])], blocks)
    for line_no, block in blocks:
        if not block.strip():
            continue
        cols = _parse_block(path, line_no, block, names, CURATED_COLUMNS)
        for c in scaled:
            cols[c] = cols[c] * scale
        cols["motion_angle"] = _radians(path, line_no, block, cols["motion_angle"], angle_unit)
        v = cols["velocity"]
        bad = (v < 0) | np.isinf(v)  # NaN is an unknown speed, kept
        if bad.any():
            row = int(np.argmax(bad))
            raise FormatError(
                f"{path}, line {_line_of_row(line_no, block, row)}: velocity {float(v[row]):g} m/s: the column "
                "is a speed (the velocity's magnitude), a finite number from 0, or nan where unknown"
            )
        yield _make_tracks(cols, min_speed)


def _radians(path: Path, first_line: int, block: bytes, angle: np.ndarray, angle_unit: AngleUnit) -> np.ndarray:
    """Motion angles in radians; in "rad", a value beyond +-2 pi (more than rounding) is an error naming its line;
    in "deg", many angles that all lie within +-2 pi (radians, read as degrees?) are a warning."""
    if angle_unit == "deg":
        finite = angle[np.isfinite(angle)]
        if finite.size >= _MIN_ROWS_FOR_SPAN_CHECK and np.ptp(finite) > 1 and np.abs(finite).max() <= MAX_RADIANS:
            warnings.warn(
                f"{path}: {finite.size:,} motion angles from line {first_line} all lie within +-2 pi "
                f"(max {np.abs(finite).max():.3g}) with angle_unit='deg'; are they radians?",
                stacklevel=4,
            )
        return np.deg2rad(angle)
    bad = np.isfinite(angle) & (np.abs(angle) > MAX_RADIANS)
    if bad.any():
        row = int(np.argmax(bad))
        line = _line_of_row(first_line, block, row)
        raise FormatError(
            f"{path}, line {line}: motion_angle {float(angle[row])!r} is not in radians (beyond +-2 pi); "
            'for degrees read with angle_unit="deg" (--angle-unit deg)'
        )
    return angle


def _chain(blocks, path):
    try:
        yield from blocks
    except FormatError:
        raise
    except (OSError, EOFError, ValueError) as err:  # pyarrow's read errors are OSError or ValueError
        raise FormatError(f"{path}: cannot read: {err}") from None


def _make_tracks(cols: dict, min_speed: float) -> Tracks:
    cols, n_bad = _finite_rows(cols)
    slow = (cols["velocity"] < min_speed) & (min_speed > 0)  # 0 keeps every row; a NaN (unknown) compares False
    n_slow = int(slow.sum())
    if n_slow:
        cols = {name: v[~slow] for name, v in cols.items()}
    return Tracks(
        time=cols["time"],
        person_id=cols["person_id"].astype(np.int64),
        x=cols["x"],
        y=cols["y"],
        velocity=cols["velocity"],
        motion_angle=cols["motion_angle"],
        n_dropped=n_bad,
        n_slow=n_slow,
    )


def _collect(path, chunks: Iterator[Tracks], length_unit: LengthUnit) -> Tracks:
    parts = list(chunks)
    if not parts or sum(len(p) for p in parts) == 0:
        dropped, slow = sum(p.n_dropped for p in parts), sum(p.n_slow for p in parts)
        raise FormatError(
            f"{path}: no valid observations"
            + (f" ({dropped} rows dropped as non-finite)" if dropped else "")
            + (f" ({slow} rows slower than min_speed, standing)" if slow else "")
        )
    tracks = Tracks.concatenate(parts)
    repeated = _repeated_rows(tracks)
    if repeated:
        warnings.warn(
            f"{path}: {repeated:,} rows repeat the person_id and time of an earlier row; they are counted again, "
            "and a prediction's observed rows hold them twice (drop the repeats if the file holds them twice)",
            stacklevel=3,
        )
    if tracks.n_dropped:
        warnings.warn(
            f"{path}: dropped {tracks.n_dropped} rows with non-finite time, x, y or motion_angle", stacklevel=3
        )
    _warn_if_implausible(as_path(path), tracks, length_unit)
    return tracks


def read_curated_csv(
    path: str | Path, length_unit: LengthUnit, angle_unit: AngleUnit = "rad", min_speed: float = DEFAULT_MIN_SPEED
) -> Tracks:
    """All of a curated BFF CSV in memory; see `iter_curated_csv`."""
    chunks = iter_curated_csv(path, length_unit, angle_unit=angle_unit, min_speed=min_speed)
    return _collect(path, chunks, length_unit)


def read_headerless_csv(
    path: str | Path, length_unit: LengthUnit = "m", angle_unit: AngleUnit = "rad", min_speed: float = DEFAULT_MIN_SPEED
) -> Tracks:
    """All of a headerless six-column CSV in memory; see `iter_headerless_csv`."""
    chunks = iter_headerless_csv(path, length_unit, angle_unit=angle_unit, min_speed=min_speed)
    return _collect(path, chunks, length_unit)


def read_atc_subsampled(
    path: str | Path, length_unit: LengthUnit = "mm", min_speed: float = DEFAULT_MIN_SPEED
) -> Tracks:
    """An ATC subsampled file of the BFF data (`atc-<day>_5.csv`, x and y in mm)."""
    return read_curated_csv(path, length_unit, min_speed=min_speed)


def read_kth_csv(path: str | Path, length_unit: LengthUnit = "m", min_speed: float = DEFAULT_MIN_SPEED) -> Tracks:
    """The KTH file of the BFF data (`kth_trajectory_data.csv`, x and y in m)."""
    return read_curated_csv(path, length_unit, min_speed=min_speed)


def read_atc_raw_csv(
    path: str | Path,
    length_unit: LengthUnit = "mm",
    angle_unit: AngleUnit = "rad",
    min_speed: float = DEFAULT_MIN_SPEED,
) -> Tracks:
    """All of an ATC raw CSV in memory; see `iter_atc_raw_csv`."""
    return _collect(path, iter_atc_raw_csv(path, length_unit, angle_unit=angle_unit, min_speed=min_speed), length_unit)


def detect_format(path: str | Path) -> TrackFormat:
    """The format of a track file from its first non-blank line: a field that is not a number means a header
    ("curated"); otherwise 6 fields are "headerless", 8 are "atc-raw". ValueError for anything else."""
    path = as_path(path)
    regular_file(path, "track file")
    first = next((block for _, block in _chain(_iter_text_blocks(path, 1 << 16), path)), b"")
    lines = first.removeprefix(_UTF8_BOM).split(b"\n")
    number, line = next(((i + 1, s.strip()) for i, s in enumerate(lines) if s.strip()), (1, b""))
    if not line:
        raise FormatError(f"{path}: empty file" if not first else f"{path}: blank lines only")
    _check_separator(path, number, line.decode(errors="replace"))
    fields = [f.strip() for f in _split(f"{path}, line {number}", line.decode(errors="replace"))]
    if not all(_NUMBER.fullmatch(f.encode()) for f in fields):
        return "curated"
    if len(fields) in (6, 8):
        return "headerless" if len(fields) == 6 else "atc-raw"
    raise FormatError(
        f"{path}, line {number}: {len(fields)} numeric fields and no header: expected 6 (headerless "
        f"{','.join(CURATED_COLUMNS)}) or 8 (ATC raw {','.join(ATC_RAW_COLUMNS)})"
    )


def write_curated_csv(tracks: Tracks, path: str | Path, length_unit: LengthUnit = "m") -> Path:
    """Write tracks in the curated BFF format, x and y in `length_unit`.

    A path ending in .gz is gzip-compressed. Written atomically.
    """
    if not isinstance(tracks, Tracks):
        raise FormatError(f"tracks: expected a Tracks (as the readers return), got {type(tracks).__name__}")
    path = as_path(path)
    scale = _check_unit(length_unit)
    _check_writable(tracks, path)
    # A structured table keeps person ids int64: a float64 column would round ids past 2^53.
    with np.errstate(over="ignore"):
        x, y = np.asarray(tracks.x, np.float64) / scale, np.asarray(tracks.y, np.float64) / scale
    if not (np.isfinite(x) == np.isfinite(tracks.x)).all() or not (np.isfinite(y) == np.isfinite(tracks.y)).all():
        raise FormatError(f"{path}: positions past 1e308 {length_unit} cannot be written in {length_unit}")
    columns = (tracks.time, tracks.person_id, x, y, tracks.velocity, tracks.motion_angle)
    table = np.empty(len(tracks), [(name, "i8" if name == "person_id" else "f8") for name in CURATED_COLUMNS])
    for name, column in zip(CURATED_COLUMNS, columns):
        table[name] = column
    xy_format = {"m": "%.6f", "cm": "%.4f", "mm": "%.3f"}[length_unit]  # to a micrometre
    with atomic_path(path) as tmp, open(tmp, "wb") as raw:
        # mtime=0 and no file name in the gzip header: the same tracks give the same bytes.
        binary = gzip.GzipFile(fileobj=raw, mode="wb", mtime=0, filename="") if path.suffix == ".gz" else raw
        with io.TextIOWrapper(binary, encoding="ascii", newline="\n") as f:
            f.write(",".join(CURATED_COLUMNS) + "\n")
            np.savetxt(f, table, fmt=["%.6f", "%d", xy_format, xy_format, "%.9g", "%.9f"], delimiter=",")
    return path


def _check_writable(tracks: Tracks, path: Path) -> None:
    """FormatError for tracks that `read_curated_csv` would refuse once written: none, ids past int64, speeds
    below 0 or infinite, angles beyond +-2 pi."""
    if len(tracks) == 0:
        raise FormatError(f"{path}: tracks: no rows to write (the reader refuses a file without observations)")
    ids = np.asarray(tracks.person_id)
    if ids.dtype.kind == "u" and ids.max() > np.iinfo(np.int64).max:
        raise FormatError(f"{path}: person_id {int(ids.max()):,} does not fit the format's int64 ids")
    velocity, angle = np.asarray(tracks.velocity, np.float64), np.asarray(tracks.motion_angle, np.float64)
    for bad, what in (
        ((velocity < 0) | np.isinf(velocity), "velocity: a speed is below 0 or infinite"),
        (np.isfinite(angle) & (np.abs(angle) > MAX_RADIANS), "motion_angle: an angle lies beyond +-2 pi"),
    ):
        if bad.any():
            row = int(np.argmax(bad))
            raise FormatError(f"{path}: {what} (row {row}), which the reader refuses")
