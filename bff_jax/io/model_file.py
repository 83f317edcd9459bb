"""Map-of-dynamics files: a map of Dirichlets on a grid with provenance (.npz), and CSV export.

One versioned layout, `bff_jax.model/2`, for priors and posteriors:

- `format` "bff_jax.model/2";
- `prior` (rows, cols, k) float32, rows summing to 1;
- `alpha` () or (rows, cols) float32, the concentration;
- `counts` (rows, cols, k), the observations already in (all zero for a prior);
- `origin` (x, y) m, `resolution` m, `shape` (rows, cols): the grid;
- `provenance`, a JSON object: how the map was made;
- `cell_<name>`: further per-cell arrays (rows, cols, ...), e.g. `cell_computed`.

The two layouts of bff_jax 0.2 still load: `bff_jax.model/1` (`bff prior` and
`bff update`) and the prior maps of `PriorMap.save` (`format_version` 1).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import re
import sys
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from bff_jax._checks import MAX_K, check_alpha, check_prior
from bff_jax._files import as_path, atomic_path, regular_file
from bff_jax._system import available_bytes
from bff_jax.dirichlet import DEFAULT_ALPHA, DirichletMap
from bff_jax.errors import FormatError
from bff_jax.grid import MAX_GRID_CELLS, Grid

MODEL_FORMAT = "bff_jax.model/2"
LEGACY_MODEL_FORMAT = "bff_jax.model/1"
LEGACY_PRIOR_MAP = "prior map (format_version 1)"
CELL_PREFIX = "cell_"
MIN_K = 2  # direction bins a model needs: with one, every person "walks" that way and scores perfectly
ONE_PER_CELL = ("computed", "people")  # the cell arrays the commands read: one value per cell
MAX_MEMBER_BYTES = 8 * MAX_GRID_CELLS * 8  # the largest grid's (rows, cols, 8) float64: anything bigger is no model
_GRID_FIELDS = ("origin", "resolution", "shape")
_FIELDS = {"format", "prior", "alpha", "counts", "provenance"}
# Derived arrays bff_jax 0.2 stored beside a posterior; the Dirichlet gives them again.
_LEGACY_DERIVED = ("probabilities", "variance", "entropy", "information_gain", "k")


@dataclasses.dataclass(frozen=True)
class Model:
    """A map of dynamics read from a file.

    Attributes:
      dirichlet: the map of Dirichlets, (rows, cols, k) prior and counts.
      grid: its cells.
      provenance: JSON-able description of how it was made.
      cells: further per-cell arrays (rows, cols, ...) stored with it.
      layout: the file layout it was read from (`MODEL_FORMAT` or an older one).
    """

    dirichlet: DirichletMap
    grid: Grid
    provenance: dict
    cells: dict
    layout: str = MODEL_FORMAT

    @functools.cached_property
    def probabilities(self) -> np.ndarray:
        """(rows, cols, k) float32 expected transitions (the posterior mean)."""
        return np.asarray(self.dirichlet.mean(), np.float32)

    def modelled_probabilities(self) -> np.ndarray:
        """`probabilities` with 0 in the cells that have no model: those the prior network skipped
        (`cell_computed` false) where nobody was observed."""
        computed = self.cells.get("computed")
        if computed is None:
            return self.probabilities
        observed = np.asarray(self.dirichlet.n_observations()) > 0
        return np.where((np.asarray(computed, bool) | observed)[..., None], self.probabilities, np.float32(0))

    @property
    def k(self) -> int:
        return self.dirichlet.k

    @property
    def n_observations(self) -> int:
        """Observations already in the map (0 for a prior)."""
        return int(np.asarray(self.dirichlet.counts, np.int64).sum())

    @property
    def kind(self) -> str:
        """ "prior" without observations, "posterior" with."""
        return "posterior" if self.n_observations else "prior"


def save_model(
    path: str | Path, dirichlet: DirichletMap, grid: Grid, provenance: dict, cells: dict | None = None
) -> Path:
    """Write a map of Dirichlets as a `bff_jax.model/2` .npz. Atomic.

    Args:
      path: the file to write.
      dirichlet: prior and counts (rows, cols, k) on `grid`, alpha () or (rows, cols).
      grid: its cells.
      provenance: a JSON object: how the map was made.
      cells: further per-cell arrays (rows, cols, ...), stored as `cell_<name>`.
    """
    path = as_path(path, "save_model: path")
    if path.is_dir():
        raise FormatError(f"save_model: {path}: is a folder, not a model file")
    if not isinstance(dirichlet, DirichletMap) or not isinstance(grid, Grid):
        raise FormatError(
            f"save_model: dirichlet, grid: a DirichletMap and a Grid, got {type(dirichlet).__name__} and "
            f"{type(grid).__name__}"
        )
    prior, counts, alpha = (np.asarray(v) for v in (dirichlet.prior, dirichlet.counts, dirichlet.alpha))
    if prior.ndim != 3 or prior.shape[:2] != grid.shape:
        raise FormatError(f"save_model: prior of shape {prior.shape} does not fit the grid {grid.shape}")
    if prior.shape[2] < MIN_K:
        raise FormatError(f"save_model: k = {prior.shape[2]} direction bin: a map of dynamics needs {MIN_K} or more")
    try:  # what load_model would refuse is never written
        check_prior(prior)
        check_alpha(alpha)
        text = json.dumps(provenance, allow_nan=False)
    except (ValueError, TypeError) as err:
        raise FormatError(f"save_model: {err} (a model file could not be read back)") from None
    except RecursionError:
        raise FormatError("save_model: provenance is nested too deep to write as JSON") from None
    if not isinstance(provenance, dict):
        raise FormatError(f"save_model: provenance: a JSON object (a dict), got {type(provenance).__name__}")
    _check_text_keys(provenance)
    if alpha.shape not in ((), grid.shape):
        raise FormatError(f"save_model: alpha must be a scalar or of shape {grid.shape}, got {alpha.shape}")
    try:
        counts = _whole_counts(counts)
    except ValueError as err:
        raise FormatError(f"save_model: {err} (a model file holds observation counts)") from None
    if cells is not None and not isinstance(cells, dict):
        raise FormatError(f"save_model: cells: a dict name -> (rows, cols, ...) array, got {type(cells).__name__}")
    cells = {name: np.asarray(v) for name, v in (cells or {}).items()}
    try:
        _check_cells(cells, grid, counts)
    except FormatError as err:
        raise FormatError(f"save_model: {err} (a model file could not be read back)") from None
    extra: dict[str, Any] = {f"{CELL_PREFIX}{name}": v for name, v in cells.items()}
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(
            f,
            format=np.array(MODEL_FORMAT),
            prior=prior.astype(np.float32),
            alpha=alpha.astype(np.float32),
            counts=counts,
            origin=np.array(grid.origin),
            resolution=np.array(grid.resolution),
            shape=np.array(grid.shape),
            provenance=np.array(text),
            **extra,
        )
    return path


def read_npz(path: Path, what: str = "model file") -> dict[str, np.ndarray]:
    """Every array of an .npz (`what` names it in errors), each member's declared size checked before anything is
    allocated."""
    try:
        regular_file(path, what)
        with open(path, "rb") as f:
            magic = f.read(6)
            f.seek(0)
            if not magic.startswith(b"PK"):
                raise FormatError(f"{path}: not a {what} (.npz): {_not_a_zip(magic)}")
            with zipfile.ZipFile(f) as archive:
                return _members(path, archive, what)
    except FormatError:
        raise
    except FileNotFoundError:
        raise FormatError(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise FormatError(f"{path}: is a folder, not a {what}") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, RuntimeError, NotImplementedError) as err:
        why = str(err).strip().splitlines()[0][:200] if str(err).strip() else type(err).__name__
        raise FormatError(f"{path}: not a {what} (.npz): {why}") from None


def _not_a_zip(magic: bytes) -> str:
    if not magic:
        return "the file is empty"
    if magic.startswith(b"\x93NUMPY"):
        return "a single NumPy array (.npy)"
    return f"not a zip archive (it starts with {magic!r})"


def _members(path: Path, archive: zipfile.ZipFile, what: str) -> dict[str, np.ndarray]:
    """The .npy members of an open archive, refusing duplicates, non-arrays, pickles and oversized arrays."""
    budget = min(MAX_MEMBER_BYTES, available_bytes() / 2)
    names = [info.filename for info in archive.infolist()]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise FormatError(f"{path}: holds {', '.join(map(repr, twice))} more than once (which one is meant?)")
    fields = {}
    for info in archive.infolist():
        if info.is_dir() or not info.filename.endswith(".npy"):
            raise FormatError(f"{path}: member {info.filename!r} is not a .npy array")
        with archive.open(info) as member:
            version = np.lib.format.read_magic(member)
            if version not in ((1, 0), (2, 0)):
                raise FormatError(f"{path}: member {info.filename!r} is .npy version {version}, not 1.0 or 2.0")
            header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, _, dtype = header(member)
        if dtype.hasobject:
            raise FormatError(f"{path}: member {info.filename!r} holds Python objects (a pickle), not numbers")
        declared = math.prod(shape) * dtype.itemsize
        if declared > budget:
            raise FormatError(
                f"{path}: member {info.filename!r} declares a {shape} {dtype} array of {declared / 1e9:.3g} GB, "
                f"more than the {budget / 1e9:.3g} GB a {what} may hold here"
            )
        with archive.open(info) as member:
            value = np.lib.format.read_array(member, allow_pickle=False)
            if value.dtype.byteorder == (">" if sys.byteorder == "little" else "<"):  # JAX reads native order only
                value = value.astype(value.dtype.newbyteorder("="))
            fields[info.filename[: -len(".npy")]] = value
    return fields


def _text(fields: dict, name: str) -> str:
    value = fields.pop(name)
    if value.shape != () or value.dtype.kind != "U":
        raise FormatError(f"field {name!r} is not a string")
    return str(value)


def _no_constant(name: str):
    raise ValueError(f"{name} is not JSON")


def _json_object(fields: dict, name: str) -> dict:
    try:
        value = json.loads(_text(fields, name), parse_constant=_no_constant) if name in fields else {}
    except ValueError as err:
        raise FormatError(f"field {name!r} is not valid JSON: {err}") from None
    except RecursionError:
        raise FormatError(f"field {name!r} is JSON nested too deep to read") from None
    if not isinstance(value, dict):
        raise FormatError(f"field {name!r} is not a JSON object")
    return value


def _grid(fields: dict) -> Grid:
    origin, resolution, shape = (fields.pop(name) for name in _GRID_FIELDS)
    for name, value in zip(_GRID_FIELDS, (origin, resolution, shape)):
        if not (np.issubdtype(value.dtype, np.number) and not np.iscomplexobj(value)):
            raise FormatError(f"{name}: must be real numbers, got {value.dtype}")
    if origin.shape != (2,) or resolution.shape != () or shape.shape != (2,):
        raise FormatError(
            f"grid fields have the wrong shapes: origin {origin.shape}, resolution {resolution.shape}, "
            f"shape {shape.shape} (expected (2,), (), (2,))"
        )
    if not (np.issubdtype(origin.dtype, np.number) and np.issubdtype(resolution.dtype, np.number)):
        raise FormatError("grid fields origin and resolution are not numbers")
    if not np.issubdtype(shape.dtype, np.integer):
        raise FormatError(f"grid field shape is not integer ({shape.dtype})")
    return Grid((float(origin[0]), float(origin[1])), float(resolution), (int(shape[0]), int(shape[1])))


def _numeric(fields: dict, name: str) -> np.ndarray:
    value = fields.pop(name)
    if value.dtype == bool or not np.issubdtype(value.dtype, np.number) or np.iscomplexobj(value):
        raise FormatError(f"field {name!r} is not real numbers ({value.dtype})")
    return value


def _whole_counts(counts: np.ndarray, name: str = "counts", what: str = "observations") -> np.ndarray:
    """Counts of a file as int32: whole numbers from 0 to the int32 maximum."""
    counts = np.asarray(counts)
    if np.iscomplexobj(counts) or not np.issubdtype(counts.dtype, np.number) or not np.all(np.isfinite(counts)):
        raise FormatError(f"{name}: must be finite real numbers")
    if not np.all(counts == np.round(counts)):
        raise FormatError(f"{name}: must be whole numbers of {what}")
    if counts.size and (counts.min() < 0 or counts.max() > np.iinfo(np.int32).max):
        raise FormatError(
            f"{name}: must be from 0 to {np.iinfo(np.int32).max:,}, got {counts.min():g} to {counts.max():g}"
        )
    return counts.astype(np.int32)


def _from_current(fields: dict) -> tuple[DirichletMap, dict, dict]:
    missing = _FIELDS - set(fields)
    if missing:
        raise FormatError(f"lacks {', '.join(sorted(missing))}")
    fields.pop("format")
    prior, alpha = (_numeric(fields, name) for name in ("prior", "alpha"))
    counts = _whole_counts(_numeric(fields, "counts"))
    provenance = _json_object(fields, "provenance")
    cells = {name[len(CELL_PREFIX) :]: fields.pop(name) for name in list(fields) if name.startswith(CELL_PREFIX)}
    if fields:
        raise FormatError(
            f"unknown fields {', '.join(sorted(fields))} (further per-cell arrays are named {CELL_PREFIX}*)"
        )
    if counts.shape != prior.shape:
        raise FormatError(f"counts of shape {counts.shape} are not one row per cell of the prior {prior.shape}")
    return DirichletMap.create(prior, alpha, counts), provenance, cells


def _from_model_v1(fields: dict) -> tuple[DirichletMap, dict, dict]:
    """bff_jax 0.2's `bff prior` / `bff update` files: probabilities, kind, provenance, and for a posterior
    prior, counts and alpha."""
    fields.pop("format", None)
    kind = _text(fields, "kind") if "kind" in fields else "prior"
    provenance = _json_object(fields, "provenance")
    if "probabilities" not in fields:
        raise FormatError("lacks probabilities")
    if kind == "prior":
        dirichlet = DirichletMap.create(_numeric(fields, "probabilities"), DEFAULT_ALPHA)
        provenance["alpha_default"] = DEFAULT_ALPHA
    elif kind == "posterior" and {"prior", "counts", "alpha"} <= set(fields):
        prior, counts, alpha = (_numeric(fields, name) for name in ("prior", "counts", "alpha"))
        dirichlet = DirichletMap.create(prior, alpha, _whole_counts(counts))
    else:
        raise FormatError(
            f"a {LEGACY_MODEL_FORMAT} file of kind {kind!r} without prior, counts and alpha: it holds no Dirichlet "
            "to convert; make it again with `bff prior` / `bff update` of this version"
        )
    provenance, cells = _legacy_rest(fields, provenance, _LEGACY_DERIVED)
    return dirichlet, provenance, cells


def _from_prior_map_v1(fields: dict) -> tuple[DirichletMap, dict, dict]:
    """bff_jax 0.2's `PriorMap.save`: prior, computed, input_resolution, window_scale, source."""
    version = _numeric(fields, "format_version")
    if version.shape != () or version != 1:
        raise FormatError(f"format_version {version!r:.40}: this version of bff_jax reads prior maps of version 1")
    provenance = _json_object(fields, "source") | {"alpha_default": DEFAULT_ALPHA}
    dirichlet = DirichletMap.create(_numeric(fields, "prior"), DEFAULT_ALPHA)
    provenance, cells = _legacy_rest(fields, provenance, ())
    return dirichlet, provenance, cells


def _legacy_rest(fields: dict, provenance: dict, derived: tuple[str, ...]) -> tuple[dict, dict]:
    """(provenance with the window's input_resolution and window_scale, cells) from what a 0.2 file has left;
    FormatError for a field 0.2 never wrote."""
    for name in ("input_resolution", "window_scale"):
        if name in fields:
            value = _numeric(fields, name)
            if value.shape != () or not np.isfinite(value) or value <= 0:
                raise FormatError(f"field {name!r} must be one positive number, got {value!r:.60}")
            provenance[name] = value.item()
    cells = {"computed": fields.pop("computed")} if "computed" in fields else {}
    unknown = sorted(set(fields) - set(derived))
    if unknown:
        raise FormatError(f"unknown fields {', '.join(unknown)} for a file of bff_jax 0.2")
    return provenance, cells


def _layout(fields: dict) -> str:
    if "format" in fields:
        value = fields["format"]
        name = str(value) if value.shape == () and value.dtype.kind == "U" else repr(value)
        if name in (MODEL_FORMAT, LEGACY_MODEL_FORMAT):
            return name
        if re.fullmatch(r"bff_jax\.model/[0-9]+", name):
            raise FormatError(f"written in layout {name}, which this version of bff_jax cannot read; upgrade bff_jax")
        raise FormatError(f"unknown format {name!r:.80}")
    if "format_version" in fields and "prior" in fields:
        return LEGACY_PRIOR_MAP
    if "probabilities" in fields:
        return LEGACY_MODEL_FORMAT
    raise FormatError("not a bff_jax model or prior map (no format field)")


def _check_text_keys(value) -> None:
    """FormatError at the first dict key inside `value` that is not a str (JSON would read it back as one)."""
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, (list, tuple)) else ()
    for key, item in items:
        if isinstance(value, dict) and not isinstance(key, str):
            raise FormatError(f"save_model: provenance: key {key!r:.60} is not text (JSON would read it back as text)")
        _check_text_keys(item)


def load_model(path: str | Path) -> Model:
    """Read a model file (`bff_jax.model/2`, or either layout of bff_jax 0.2).

    Files of bff_jax 0.2 load as they are: a prior gets alpha = 5 (the
    paper's; it stored none) and no counts, a posterior its prior, alpha and
    counts; arrays derived from them (probabilities, variance, ...) are
    computed again.

    Raises ValueError naming the file for anything that is not a readable
    model: a missing, empty, truncated or non-.npz file, missing or unknown
    fields, fields of the wrong type or shape, bad JSON provenance, a prior
    whose rows are not distributions, negative counts or alpha, a layout
    newer than this version.
    """
    path = as_path(path, "load_model: path")
    fields = read_npz(path)
    try:
        layout = _layout(fields)
        missing = set(_GRID_FIELDS) - set(fields)
        if missing:
            raise FormatError(f"lacks {', '.join(sorted(missing))}")
        grid = _grid(fields)
        read = {MODEL_FORMAT: _from_current, LEGACY_MODEL_FORMAT: _from_model_v1, LEGACY_PRIOR_MAP: _from_prior_map_v1}
        dirichlet, provenance, cells = read[layout](fields)
    except (TypeError, ValueError) as err:
        raise FormatError(f"{path}: malformed model file: {err}") from None
    if dirichlet.prior.ndim != 3 or dirichlet.shape != grid.shape:
        raise FormatError(f"{path}: prior of shape {dirichlet.prior.shape} does not fit the grid {grid.shape}")
    if dirichlet.k < MIN_K:
        raise FormatError(f"{path}: k = {dirichlet.k} direction bin: a map of dynamics needs {MIN_K} or more")
    if dirichlet.k > MAX_K:
        raise FormatError(f"{path}: k = {dirichlet.k} direction bins, more than the {MAX_K} bff_jax works with")
    if np.shape(dirichlet.alpha) not in ((), grid.shape):
        raise FormatError(f"{path}: alpha of shape {np.shape(dirichlet.alpha)} does not fit the grid {grid.shape}")
    try:
        _check_cells(cells, grid, np.asarray(dirichlet.counts))
    except FormatError as err:
        raise FormatError(f"{path}: {err}") from None
    if "people" in cells:
        cells["people"] = cells["people"].astype(np.int32)
    return Model(dirichlet, grid, provenance, cells, layout)


def _check_cells(cells: dict[str, np.ndarray], grid: Grid, counts: np.ndarray) -> None:
    """FormatError unless every per-cell array fits the grid, holds numbers (or bools), `computed` is bool and
    `people` whole numbers, none above the observations of its cell (a person seen there left one at least)."""
    for name, value in cells.items():
        if not isinstance(name, str) or not name.isidentifier():
            raise FormatError(f"cell array name {name!r}: letters, digits and underscores")
        if value.dtype != bool and (np.iscomplexobj(value) or not np.issubdtype(value.dtype, np.number)):
            raise FormatError(f"cell array {name!r}: must hold real numbers or bools, got {value.dtype}")
        if value.shape[:2] != grid.shape or (name in ONE_PER_CELL and value.shape != grid.shape):
            raise FormatError(f"cell array {name!r} of shape {value.shape} does not fit the grid {grid.shape}")
    if "computed" in cells and cells["computed"].dtype != bool:
        raise FormatError(f"cell array 'computed' must be bool, got {cells['computed'].dtype}")
    if "people" in cells:
        people = _whole_counts(cells["people"], "cell_people (people seen per cell)", "people")
        more = people > counts.sum(-1)
        if more.any():
            cell = tuple(int(i) for i in np.argwhere(more)[0])
            raise FormatError(
                f"cell_people: {int(more.sum())} cells count more people than observations, the first {cell} "
                f"({people[cell]} people, {int(counts[cell].sum())} observations)"
            )


def export_csv(model: Model, path: str | Path) -> Path:
    """CSV with x, y (cell centre, metres), n (observations in the cell) and p0..p{k-1}, one row per cell.

    Centres are written to millimetres, or finer on cells under 0.5 m: to within a thousandth of a cell."""
    if not isinstance(model, Model):
        raise FormatError(f"export_csv: model: a Model (load_model), got {type(model).__name__}")
    path = as_path(path, "export_csv: path")
    cx, cy = model.grid.cell_centres()
    p = model.probabilities
    n = np.asarray(model.dirichlet.n_observations(), np.float64)
    table = np.column_stack([cx.ravel(), cy.ravel(), n.ravel(), p.reshape(-1, model.k)])
    header = ",".join(["x", "y", "n", *(f"p{i}" for i in range(model.k))])
    decimals = max(3, math.ceil(-math.log10(model.grid.resolution)) + 2)
    fmt = [f"%.{decimals}f"] * 2 + ["%.10g", *["%.6f"] * model.k]
    with atomic_path(as_path(path)) as tmp:
        np.savetxt(tmp, table, delimiter=",", header=header, comments="", fmt=fmt)
    return as_path(path)
