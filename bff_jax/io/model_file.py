"""Map-of-dynamics files: probabilities on a grid with provenance (.npz), and CSV export."""

from __future__ import annotations

import dataclasses
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from bff_jax._checks import check_model
from bff_jax._files import atomic_path
from bff_jax.grid import Grid

MODEL_FORMAT = "bff_jax.model/1"


@dataclasses.dataclass(frozen=True)
class Model:
    """A map of dynamics read from a file.

    Attributes:
      probabilities: (rows, cols, k); rows summing to 0 mean "no model".
      grid: its cells.
      kind: "prior" or "posterior" (or "floor field").
      provenance: JSON-able description of how it was made.
      arrays: any further arrays stored with it (prior, counts, alpha, ...).
    """

    probabilities: np.ndarray
    grid: Grid
    kind: str
    provenance: dict
    arrays: dict

    @property
    def k(self) -> int:
        return int(self.probabilities.shape[-1])


def save_model(path: str | Path, probabilities, grid: Grid, kind: str, provenance: dict, **arrays) -> Path:
    """Write a .npz with keys probabilities, origin, resolution, shape, k, kind,
    format, provenance (JSON) and the extra arrays. Atomic."""
    path = Path(path)
    probabilities = np.asarray(probabilities, np.float32)
    if probabilities.shape[:2] != grid.shape:
        raise ValueError(f"save_model: probabilities {probabilities.shape} do not match grid {grid.shape}")
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(
            f,
            probabilities=probabilities,
            origin=np.array(grid.origin),
            resolution=np.array(grid.resolution),
            shape=np.array(grid.shape),
            k=np.array(probabilities.shape[-1]),
            kind=np.array(kind),
            format=np.array(MODEL_FORMAT),
            provenance=np.array(json.dumps(provenance)),
            **_as_arrays(arrays),
        )
    return path


def _as_arrays(arrays: dict) -> dict[str, Any]:
    return {name: np.asarray(v) for name, v in arrays.items()}


def load_model(path: str | Path) -> Model:
    """Read a model file, or a prior map written by `PriorMap.save`.

    Raises ValueError naming the file for anything that is not a readable
    model: a missing, empty, truncated or non-.npz file, missing fields,
    fields of the wrong type or shape, bad JSON provenance, rows that are not
    distributions.
    """
    path = Path(path)
    try:
        # Our own handle: np.load leaves its file open when the archive is truncated.
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
            fields = {name: z[name] for name in z.files}
    except FileNotFoundError:
        raise ValueError(f"{path}: no such model file") from None
    except IsADirectoryError:
        raise ValueError(f"{path}: is a folder, not a model file") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise ValueError(f"{path}: not a model file (.npz): {err or type(err).__name__}") from None
    key = "probabilities" if "probabilities" in fields else "prior" if "prior" in fields else None
    missing = {"origin", "resolution", "shape"} - set(fields)
    if key is None or missing:
        raise ValueError(
            f"{path}: not a bff_jax model or prior map "
            f"(lacks {'probabilities' if key is None else ', '.join(sorted(missing))})"
        )
    try:
        grid = Grid(
            tuple(fields.pop("origin").tolist()), fields.pop("resolution").item(), tuple(fields.pop("shape").tolist())
        )
        probabilities = np.asarray(fields.pop(key), np.float64)
        kind = str(fields.pop("kind", "prior"))
        provenance = json.loads(str(fields.pop("provenance", fields.pop("source", "{}"))))
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: malformed model file: {err}") from None
    if probabilities.ndim != 3 or probabilities.shape[:2] != grid.shape:
        raise ValueError(f"{path}: probabilities of shape {probabilities.shape} do not fit the grid {grid.shape}")
    if not isinstance(provenance, dict):
        raise ValueError(f"{path}: malformed model file: provenance is not a JSON object")
    check_model(probabilities, name=str(path))
    for name in ("k", "format", "format_version"):
        fields.pop(name, None)
    return Model(probabilities.astype(np.float32), grid, kind, provenance, fields)


def export_csv(model: Model, path: str | Path) -> Path:
    """CSV with x, y (cell centre, metres) and p0..p{k-1}, one row per cell that has a model."""
    cx, cy = model.grid.cell_centres()
    p = model.probabilities
    keep = p.sum(-1) > 0
    table = np.column_stack([cx[keep], cy[keep], p[keep]])
    header = ",".join(["x", "y", *(f"p{i}" for i in range(model.k))])
    with atomic_path(Path(path)) as tmp:
        np.savetxt(tmp, table, delimiter=",", header=header, comments="", fmt=["%.3f", "%.3f", *["%.6f"] * model.k])
    return Path(path)
