"""CLiFF-maps, the mixture maps of dynamics of mod_ros and CLiFF-LHMP: reading and writing both file formats.

A CLiFF-map (Kucner et al., IEEE RA-L 2017) holds, at each location of a
regular grid, a mixture of semi-wrapped Gaussians over (motion angle, speed).
Two formats are in use:

- CSV (CLiFF-LHMP): no header, one component per line, 11 columns
  `x, y, motion_angle, speed, cov11, cov12, cov21, cov22, weight,
  motion_ratio, observation_ratio`; a location's components share its x, y.
- XML (the mod_ros server and RViz plugin): `<map><parameters>` (x_min,
  x_max, y_min, y_max, step, radious, wind) and `<locations>`, each
  `<location>` with `<id>`, `<pose><x><y>` and zero or more `<distribution>`
  with `<P>` (weight), `<M><th><r>` (mean angle, speed) and `<Cov>`
  (`e_11`, `e_12`, `e_21`, `e_22`).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from bff_jax._checks import scalar
from bff_jax._files import as_path, atomic_path, regular_file, text_lines
from bff_jax.cliff_maps import MAX_CORRELATION, MAX_LOCATION, MAX_RADIANS, CliffMap, check_cliff
from bff_jax.errors import FormatError

CSV_COLUMNS = (
    "x",
    "y",
    "motion_angle",
    "speed",
    "cov11",
    "cov12",
    "cov21",
    "cov22",
    "weight",
    "motion_ratio",
    "observation_ratio",
)
FORMATS = ("xml", "csv")
_XML_PARAMETERS = ("x_min", "x_max", "y_min", "y_max", "step", "radious", "wind")


def _check_component(where: str, angle: float, speed: float, cov: np.ndarray, weight: float) -> None:
    values = [angle, speed, weight, *cov.ravel()]
    if not all(math.isfinite(v) for v in values):
        raise FormatError(f"{where}: a value is not a finite number")
    if abs(angle) > MAX_RADIANS:
        raise FormatError(f"{where}: mean angle {angle:g} is beyond +-2 pi: CLiFF-maps hold radians (degrees?)")
    if weight < 0:
        raise FormatError(f"{where}: weight {weight:g} is negative")
    if speed < 0:
        raise FormatError(f"{where}: mean speed {speed:g} m/s is negative")
    if cov[0, 0] < 0 or cov[1, 1] < 0:
        raise FormatError(f"{where}: a variance is negative (cov11 {cov[0, 0]:g}, cov22 {cov[1, 1]:g})")
    if not math.isclose(cov[0, 1], cov[1, 0], rel_tol=1e-6, abs_tol=1e-9):
        raise FormatError(f"{where}: the covariance is not symmetric (cov12 {cov[0, 1]:g}, cov21 {cov[1, 0]:g})")
    # Files round to 5 digits: the shared ones hold correlations up to 1.00004 in magnitude; 1.005 is rounding.
    with np.errstate(over="ignore"):  # variances of 1e200: an infinite product is still a bound
        beyond = cov[0, 1] ** 2 > MAX_CORRELATION**2 * cov[0, 0] * cov[1, 1] + 1e-12
    if beyond:
        raise FormatError(
            f"{where}: the covariance is not positive semi-definite (cov11 {cov[0, 0]:g}, cov12 {cov[0, 1]:g}, "
            f"cov22 {cov[1, 1]:g}: a correlation beyond +-1)"
        )


def _float(text: str) -> float:
    """A number as the formats write it (Python's float() also takes '1_0'; the formats do not)."""
    if "_" in text:
        raise FormatError(text)
    return float(text)


def _check_some_weight(path: Path, weights) -> None:
    if not any(w > 0 for w in weights):
        raise FormatError(f"{path}: no component has a weight above 0: the map models no motion")


def read_cliff_csv(path: str | Path) -> CliffMap:
    """A CLiFF-LHMP CSV (11 columns, no header), locations in order of first appearance.

    Raises ValueError naming the file, line and location for a malformed row
    (ratios outside 0..1 included), for components of one location that
    disagree on its ratios, and for a map without any weight above 0.
    """
    path = as_path(path)
    _check_file(path)
    order: dict[tuple[float, float], list[tuple]] = {}
    last = None
    ratios: dict[tuple[float, float], tuple[float, float, int]] = {}
    for line_no, line in enumerate(text_lines(path, "a CLiFF-map CSV", "utf-8-sig"), 1):
        text = line.strip()
        if not text:
            continue
        v = _csv_numbers(path, line_no, text)
        key = (v[0], v[1])
        where = f"{path}: line {line_no} (location x {v[0]:.10g}, y {v[1]:.10g})"
        if key in order and key != last:
            raise FormatError(
                f"{where}: this location began on line {ratios[key][2]} and another came between; a location's "
                "lines are consecutive (two positions written to one by rounding?)"
            )
        last = key
        if not (math.isfinite(v[0]) and math.isfinite(v[1])):
            raise FormatError(f"{where}: the position is not finite")
        if max(abs(v[0]), abs(v[1])) >= MAX_LOCATION:
            raise FormatError(f"{where}: the position lies past {MAX_LOCATION:.0e} m from 0")
        cov = np.array(v[4:8]).reshape(2, 2)
        _check_component(where, v[2], v[3], cov, v[8])
        if not all(0 <= r <= 1 for r in v[9:]):
            raise FormatError(f"{where}: motion_ratio {v[9]:g} and observation_ratio {v[10]:g} must lie in 0..1")
        if key in ratios and ratios[key][:2] != (v[9], v[10]):
            raise FormatError(
                f"{where}: motion_ratio, observation_ratio {v[9]:g}, {v[10]:g} differ from "
                f"{ratios[key][0]:g}, {ratios[key][1]:g} on line {ratios[key][2]} of the same location"
            )
        ratios.setdefault(key, (v[9], v[10], line_no))
        order.setdefault(key, []).append((v[2], v[3], cov, v[8]))
    if not order:
        raise FormatError(f"{path}: no components (an empty CLiFF-map CSV)")
    _check_some_weight(path, [c[3] for mixture in order.values() for c in mixture])
    keys = list(order)
    return CliffMap.from_components(
        [order[k] for k in keys],
        np.array(keys),
        [ratios[k][0] for k in keys],
        [ratios[k][1] for k in keys],
    )


def _csv_numbers(path: Path, line_no: int, text: str) -> list[float]:
    """The 11 numbers of one CSV line; FormatError naming the file and line otherwise."""
    fields = text.split(",")
    if line_no == 1 and [f.strip() for f in fields[:4]] == ["x", "y", "n", "p0"]:
        raise FormatError(
            f"{path}: bff export's table of probabilities (x, y, n, p0, ...), not a CLiFF-map; "
            "bff export --to cliff-csv writes one"
        )
    if len(fields) != len(CSV_COLUMNS):
        raise FormatError(
            f"{path}: line {line_no}: {len(fields)} columns, expected {len(CSV_COLUMNS)} "
            f"({', '.join(CSV_COLUMNS)}; no header)"
        )
    try:
        return [_float(s) for s in fields]
    except ValueError:
        header = " (a header? CLiFF-map CSVs have none)" if line_no == 1 else ""
        raise FormatError(f"{path}: line {line_no}: not numbers{header}: {text[:80]!r}") from None


def _number(fields: dict, tag: str, where: str) -> float:
    """The number of child `tag` ("M/th": a grandchild) from `_children` of an element."""
    head, _, rest = tag.partition("/")
    child = fields.get(head)
    if rest and child is not None:
        child = _children(child).get(rest)
    text = None if child is None or child.text is None else child.text.strip()
    if not text:
        raise FormatError(f"{where}: missing <{tag.replace('/', '><')}>")
    try:
        return _float(text)
    except ValueError:
        raise FormatError(f"{where}: <{tag}> is not a number: {text[:40]!r}") from None


class _Twice(FormatError):
    """A value element given twice (named by the reader with its file and location)."""


_ONCE = {"P", "M", "Cov", "th", "r", "e_11", "e_12", "e_21", "e_22", "pose", "x", "y", "id"}  # values, not <p/>


def _children(element: ET.Element) -> dict:
    """{tag: the child of that tag}: one pass over the children (ElementPath searches are slow); a value
    (`_ONCE`) given twice is refused, as which one is meant is unknown."""
    out: dict = {}
    for child in element:
        if child.tag in out and child.tag in _ONCE:
            raise _Twice(f"<{element.tag}> holds <{child.tag}> twice: which is meant?")
        out.setdefault(child.tag, child)
    return out


def _distribution(dist: ET.Element, where: str) -> tuple:
    """(angle, speed, cov, weight) of a <distribution>, checked."""
    fields = _children(dist)
    cov = np.array([[_number(fields, f"Cov/e_{r}{c}", where) for c in (1, 2)] for r in (1, 2)])
    angle, speed, weight = _number(fields, "M/th", where), _number(fields, "M/r", where), _number(fields, "P", where)
    _check_component(where, angle, speed, cov, weight)
    return angle, speed, cov, weight


def read_cliff_xml(path: str | Path) -> CliffMap:
    """A mod_ros XML CLiFF-map; locations without distributions are kept (all weights 0, no model).

    Raises ValueError naming the file and the location (id and position) for
    malformed XML, a missing field, a value that is not a finite number, two
    locations at one position, and a map without any weight above 0. Read in
    one streaming pass (each location dropped once read), so the time is
    linear in the file's size.
    """
    path = as_path(path)
    _check_file(path)
    xy: list[tuple[float, float]] = []
    components: list[list[tuple]] = []
    seen: dict[tuple[float, float], str] = {}
    root_tag, in_locations, open_locations = None, False, 0
    try:
        for event, element in ET.iterparse(path, events=("start", "end")):
            if element.tag == "locations":
                open_locations += 1 if event == "start" else -1
            if event == "start":
                continue
            root_tag = element.tag  # the last element to end is the root
            in_locations = in_locations or element.tag == "locations"
            if element.tag != "location":
                continue
            index = len(xy) + 1
            if not open_locations:
                raise FormatError(f"{path}: location {index} lies outside <locations>")
            location = _children(element)
            ident = (location["id"].text or str(index)).strip() if "id" in location else str(index)
            where = f"{path}: location {index} (id {ident})"
            x, y = _number(location, "pose/x", where), _number(location, "pose/y", where)
            if not (math.isfinite(x) and math.isfinite(y)):
                raise FormatError(f"{where}: the position is not finite")
            if max(abs(x), abs(y)) >= MAX_LOCATION:
                raise FormatError(f"{where}: the position lies past {MAX_LOCATION:.0e} m from 0")
            where = f"{path}: location {index} (id {ident}, x {x:.10g}, y {y:.10g})"
            if (x, y) in seen:
                raise FormatError(f"{where}: the same position as the location with id {seen[x, y]}")
            seen[x, y] = ident
            mixture = [
                _distribution(dist, f"{where}: distribution {j}")
                for j, dist in enumerate((c for c in element if c.tag == "distribution"), 1)
            ]
            xy.append((x, y))
            components.append(mixture)
            element.clear()
    except (ET.ParseError, LookupError) as err:  # LookupError: an encoding Python does not know
        raise FormatError(f"{path}: not well-formed XML: {err}") from None
    except _Twice as err:
        raise FormatError(f"{path}: location {len(xy) + 1}: {err}") from None
    if root_tag != "map" or not in_locations:
        raise FormatError(f"{path}: not a mod_ros CLiFF-map (expected <map> with <locations>, got <{root_tag}>)")
    if not xy:
        raise FormatError(f"{path}: <locations> holds no <location>")
    _check_some_weight(path, [c[3] for mixture in components for c in mixture])
    return CliffMap.from_components(components, np.array(xy))


def read_cliff(path: str | Path) -> CliffMap:
    """A CLiFF-map file, XML or CSV by its suffix (.xml; anything else is read as CSV)."""
    if not isinstance(path, (str, Path)):
        raise FormatError(f"path: a CLiFF-map file's path, got {type(path).__name__}")
    return read_cliff_xml(path) if cliff_format(path) == "xml" else read_cliff_csv(path)


def cliff_format(path: str | Path) -> str:
    """ "xml" for a .xml file, else "csv"."""
    return "xml" if Path(path).suffix.lower() == ".xml" else "csv"


def _check_file(path: Path) -> None:
    regular_file(path, "CLiFF-map file")


def _rows(cliff: CliffMap):
    """(location, component) index pairs of the components with a weight above 0."""
    return zip(*np.nonzero(np.asarray(cliff.weight) > 0))


def write_cliff_csv(cliff: CliffMap, path: str | Path) -> Path:
    """The CLiFF-LHMP CSV of a map (components of weight 0 and locations without any are not written).

    Ratios the map lacks (NaN) are written as 1.
    """
    check_cliff(cliff, files=True)
    path = as_path(path)
    if cliff_format(path) == "xml":
        raise FormatError(f"{path}: read_cliff reads a .xml file as XML; name the CSV otherwise (.csv)")
    xy, angle, speed, cov, weight = (
        np.asarray(a, np.float64) for a in (cliff.xy, cliff.angle, cliff.speed, cliff.cov, cliff.weight)
    )
    motion = np.nan_to_num(np.asarray(cliff.motion_ratio, np.float64), nan=1.0)
    observed = np.nan_to_num(np.asarray(cliff.observation_ratio, np.float64), nan=1.0)
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as f:
        for i, j in _rows(cliff):  # written as made: memory stays that of the map, however many rows
            values = (angle[i, j], speed[i, j], *cov[i, j].ravel(), weight[i, j], motion[i], observed[i])
            f.write(",".join([_exact(xy[i, 0]), _exact(xy[i, 1]), *(_g(v) for v in values)]) + "\n")
    return path


def write_cliff_xml(cliff: CliffMap, path: str | Path, step: float, radius: float | None = None) -> Path:
    """The mod_ros XML of a map: every location, with its components of weight above 0.

    Args:
      step: the spacing of the locations, metres (`<step>`).
      radius: `<radious>`, the radius each location stood for when the map
        was built (default: `step`).
    """
    check_cliff(cliff, files=True)
    path = as_path(path)
    if cliff_format(path) != "xml":
        raise FormatError(f"{path}: read_cliff reads only a .xml file as XML; end its name in .xml")
    step = scalar(step, "step", lambda v: v > 0, "the locations' spacing, positive metres")
    radius = step if radius is None else scalar(radius, "radius", lambda v: v > 0, "positive metres")
    xy = np.asarray(cliff.xy, np.float64)
    angle, speed, cov, weight = (np.asarray(a, np.float64) for a in (cliff.angle, cliff.speed, cliff.cov, cliff.weight))
    box = (xy[:, 0].min(), xy[:, 0].max(), xy[:, 1].min(), xy[:, 1].max())
    values = (*box, step, radius, 0)
    head = ['<?xml version="1.0" encoding="utf-8"?>', '<map version="0.1">', "   <parameters>"]
    head += [f"      <{name}>{_exact(v)}</{name}>" for name, v in zip(_XML_PARAMETERS, values)]
    head += ["   </parameters>", "   <locations>"]
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as f:
        f.write("\n".join(head) + "\n")
        for i in range(len(xy)):  # written location by location: memory stays that of the map
            f.write("\n".join(_xml_location(i, xy[i], angle[i], speed[i], cov[i], weight[i])) + "\n")
        f.write("   </locations>\n</map>\n")
    return path


def _xml_location(i: int, xy, angle, speed, cov, weight) -> list[str]:
    """The lines of location i (its components of weight above 0) in the mod_ros XML."""
    out = [
        "      <location>",
        f"         <id>{i + 1}</id>",
        "         <p/>",
        "         <q/>",
        "         <pose>",
        f"            <x>{_exact(xy[0])}</x>",
        f"            <y>{_exact(xy[1])}</y>",
        "         </pose>",
        "         <p/>",
    ]
    for j in np.flatnonzero(weight > 0):
        c = cov[j]
        out += [
            "         <distribution>",
            "            <Cluster>-1</Cluster>",
            f"            <P>{_g(weight[j])}</P>",
            f"            <M>\n               <th>{_g(angle[j])}</th>\n               <r>{_g(speed[j])}</r>",
            "            </M>",
            "            <Cov>",
            *(f"               <e_{r + 1}{s + 1}>{_g(c[r, s])}</e_{r + 1}{s + 1}>" for r in (0, 1) for s in (0, 1)),
            "            </Cov>",
            "         </distribution>",
        ]
    return out + ["      </location>"]


def _g(value: float) -> str:
    """A component's value: 9 significant digits keep a float32 exactly."""
    return f"{float(value):.9g}"


def _exact(value: float) -> str:
    """A position: the shortest text that reads back as the same float64 (UTM coordinates need all digits)."""
    return repr(float(value))
