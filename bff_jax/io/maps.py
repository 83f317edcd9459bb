"""Occupancy maps in the ROS map_server format (YAML + PGM/PNG image)."""

from __future__ import annotations

import dataclasses
import math
import os
import warnings
from pathlib import Path

import numpy as np
import yaml
from PIL import Image

from bff_jax._checks import check_real, real_array, scalar
from bff_jax._files import as_path, atomic_path, regular_file
from bff_jax.errors import FormatError, InputError
from bff_jax.grid import Grid, cell_floor
from bff_jax.io.map_yaml import load_map_yaml, show

OCCUPIED = 100
FREE = 0
UNKNOWN = -1

_MODES = ("trinary", "scale", "raw")
# 10,000 x 10,000 pixels: 500 m x 500 m at 0.05 m/px, or 100 m x 100 m at 0.01 m/px.
MAX_MAP_PIXELS = 100_000_000
MIN_MAP_RESOLUTION, MAX_MAP_RESOLUTION = 1e-4, 1e3  # m/px: a tenth of a millimetre to a kilometre per pixel
_REQUIRED_KEYS = ("image", "resolution", "origin")


@dataclasses.dataclass(frozen=True)
class OccupancyMap:
    """An occupancy grid as nav_msgs/OccupancyGrid holds it.

    Attributes:
      values: (rows, cols) int8, row 0 at the lowest y (the image's bottom
        row): 100 occupied, 0 free, -1 unknown, 1..99 in "scale" mode.
      grid: the pixels as a Grid (origin = world position of the lower-left
        pixel's corner, resolution in metres per pixel).
    """

    values: np.ndarray
    grid: Grid

    def __post_init__(self):
        if not isinstance(self.grid, Grid):
            raise FormatError(f"OccupancyMap: grid must be a bff_jax.Grid, got {type(self.grid).__name__}")
        check_real(self.values, "OccupancyMap: values")
        values = np.asarray(self.values)
        if values.ndim != 2 or values.shape != self.grid.shape:
            raise FormatError(f"OccupancyMap: values shape {values.shape} does not match grid shape {self.grid.shape}")
        if not (np.issubdtype(values.dtype, np.integer) or np.issubdtype(values.dtype, np.floating)):
            raise FormatError(f"OccupancyMap: values must be whole numbers from -1 to 100, got dtype {values.dtype}")
        whole = np.isfinite(values) & (values == np.round(values)) & (values >= -1) & (values <= 100)
        if not whole.all():
            bad = values[~whole].flat[0].item()
            raise FormatError(
                f"OccupancyMap: values must be whole numbers from -1 (unknown) to 100 (occupied); "
                f"{int((~whole).sum())} are not, the first {bad!r}"
            )
        object.__setattr__(self, "values", values.astype(np.int8, copy=False))

    @classmethod
    def from_occupied(cls, occupied, origin=(0.0, 0.0), resolution: float = 0.05) -> OccupancyMap:
        """A trinary map from a bool (rows, cols) array (or 0s and 1s), row 0 at the lowest y."""
        occupied = np.asarray(occupied)
        if occupied.dtype != bool and not (
            np.issubdtype(occupied.dtype, np.number) and np.isin(occupied, (0, 1)).all()
        ):
            raise FormatError(f"from_occupied: occupied must be bools (or 0 and 1), got {occupied.dtype}")
        occupied = occupied.astype(bool)
        values = np.where(occupied, OCCUPIED, FREE).astype(np.int8)
        return cls(values, Grid(origin, resolution, occupied.shape))

    @property
    def occupied(self) -> np.ndarray:
        """(rows, cols) bool, True where the cell is occupied (value > 50)."""
        return self.values > 50

    @property
    def unknown(self) -> np.ndarray:
        return self.values < 0

    @property
    def resolution(self) -> float:
        return self.grid.resolution

    @property
    def origin(self) -> tuple[float, float]:
        return self.grid.origin

    def image_pixel(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Image (row, col) of world points, rows top-down as in the file.

        Args:
          x, y: (...) metres.

        Returns:
          int64 (...) image row and column; points off the map give indices
          outside [0, height) x [0, width).
        """
        row, col = self.grid.cells(x, y)
        return self.grid.shape[0] - 1 - row, col

    def pixel_centre(self, image_row, image_col) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) in metres of image pixel centres (rows top-down)."""
        rows = self.grid.shape[0]
        image_row, image_col = real_array(image_row, "image_row"), real_array(image_col, "image_col")
        x = self.origin[0] + (image_col + 0.5) * self.resolution
        y = self.origin[1] + (rows - 1 - image_row + 0.5) * self.resolution
        return x, y

    def crop(self, x_min: float, y_min: float, x_max: float, y_max: float) -> OccupancyMap:
        """The pixels that overlap the world box [x_min, x_max] x [y_min, y_max]."""
        x_min, y_min, x_max, y_max = (
            scalar(v, f"crop: {n}") for v, n in zip((x_min, y_min, x_max, y_max), ("x_min", "y_min", "x_max", "y_max"))
        )
        if not (x_max > x_min and y_max > y_min):
            raise FormatError(f"crop: empty box x [{x_min}, {x_max}], y [{y_min}, {y_max}]")
        ox, oy = self.origin
        res = self.resolution
        rows, cols = self.grid.shape
        with np.errstate(over="ignore", invalid="ignore"):  # a box far beyond tiny pixels: clipped all the same
            edges = np.array(  # an edge within rounding is one: ceil(q) is -floor(-q)
                [cell_floor(np.array(v), o, res) for v, o in ((x_min, ox), (y_min, oy))]
                + [-cell_floor(-np.array(v), -o, res) for v, o in ((x_max, ox), (y_max, oy))]
            )
        edges = np.clip(np.nan_to_num(edges), -1.0, float(max(rows, cols)) + 1.0)
        c0, r0 = max(0, math.floor(edges[0])), max(0, math.floor(edges[1]))
        c1, r1 = min(cols, math.ceil(edges[2])), min(rows, math.ceil(edges[3]))
        if c1 <= c0 or r1 <= r0:
            raise FormatError(f"crop: box x [{x_min}, {x_max}], y [{y_min}, {y_max}] does not overlap the map")
        grid = Grid((ox + c0 * res, oy + r0 * res), res, (r1 - r0, c1 - c0))
        return OccupancyMap(self.values[r0:r1, c0:c1].copy(), grid)


_KNOWN_KEYS = (*_REQUIRED_KEYS, "negate", "occupied_thresh", "free_thresh", "mode")


def check_occupancy(occupancy, name: str = "occupancy") -> None:
    """InputError unless `occupancy` is an OccupancyMap (`read_ros_map`, ...)."""
    if not isinstance(occupancy, OccupancyMap):
        raise InputError(f"{name}: an OccupancyMap (read_ros_map, ...), got {type(occupancy).__name__}")


def _warn_unknown_keys(meta: dict, path: Path) -> None:
    """A key map_server does not read is most likely a misspelt one, whose default would be used silently."""
    import difflib

    for key in meta:
        if key not in _KNOWN_KEYS:
            near = difflib.get_close_matches(str(key), _KNOWN_KEYS, n=1)
            hint = f" (did you mean {near[0]}?)" if near else ""
            warnings.warn(f"{path}: key {show(key)} is not read{hint}", stacklevel=3)


def _yaml_error(path, message):
    return FormatError(f"{path}: {message}")


def _number(meta, key, path, default=None):
    if key not in meta:
        if default is None:
            raise _yaml_error(path, f"missing key '{key}'")
        return default
    value = meta[key]
    if not _finite(value):
        raise _yaml_error(path, f"key '{key}' must be a finite number, got {show(value)}")
    return float(value)


def _finite(value) -> bool:
    """A number (not a bool) that is finite as a float (a 400-digit integer is not)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def _occupancy_from_pixels(pixels: np.ndarray, negate: bool, occ_th: float, free_th: float, mode: str) -> np.ndarray:
    """map_server's binarisation of an (h, w[, c]) uint8 image, rows top-down."""
    if pixels.ndim == 2:
        colour, alpha = pixels.astype(np.float64), None
    else:
        channels = pixels.shape[2]
        has_alpha = channels in (2, 4)
        colour = pixels[..., : channels - 1 if has_alpha else channels].astype(np.float64).mean(axis=2)
        alpha = pixels[..., -1] if has_alpha else None
    if negate:
        colour = 255.0 - colour
    if mode == "raw":
        # As ROS map servers read raw maps: the value itself where it is 0..100, unknown elsewhere.
        raw = np.round(colour)
        return np.where((raw >= 0) & (raw <= 100), raw, UNKNOWN).astype(np.int8)
    occ = (255.0 - colour) / 255.0
    values = np.full(occ.shape, UNKNOWN, dtype=np.int8)
    values[occ > occ_th] = OCCUPIED
    values[occ < free_th] = FREE
    if mode == "scale":
        between = (occ <= occ_th) & (occ >= free_th)
        if alpha is not None:
            between &= alpha > 0
        ratio = (occ - free_th) / (occ_th - free_th)
        values[between] = np.floor(1 + 98 * ratio[between]).astype(np.int8)  # map_server's cast truncates
    return values


# Image modes read through a conversion to grey or colour (CMYK's four channels are not RGB plus alpha).
_CONVERTED = {
    "1": "L",
    "P": "RGBA",
    "PA": "RGBA",
    "La": "LA",
    "RGBa": "RGBA",
    "RGBX": "RGB",
    "CMYK": "RGB",
    "YCbCr": "RGB",
    "LAB": "RGB",
    "HSV": "RGB",
}


def _read_image(image_path: Path, yaml_path: Path) -> np.ndarray:
    """(h, w[, c]) uint8 pixels of an 8-bit grey, grey+alpha, RGB or RGBA image of at most MAX_MAP_PIXELS."""
    try:
        with warnings.catch_warnings():
            # Pillow's own bomb check warns from 89 M pixels and fails from 179 M; ours is below, with a clear message.
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            img = Image.open(image_path)
        with img:
            width, height = img.size
            if width * height > MAX_MAP_PIXELS:
                raise FormatError(
                    f"{width} x {height} pixels is more than the {MAX_MAP_PIXELS:,} pixels a map may have; "
                    "crop or downsample it"
                )
            mode = img.mode
            pixels = np.asarray(img.convert(_CONVERTED[mode]) if mode in _CONVERTED else img)
    except FileNotFoundError:
        raise FormatError(f"{yaml_path}: image file {image_path} not found") from None
    except Image.DecompressionBombError as err:
        raise FormatError(
            f"{image_path}: cannot read map image: more than the {MAX_MAP_PIXELS:,} pixels a map may have ({err}); "
            "crop or downsample it"
        ) from None
    except (OSError, SyntaxError, ValueError) as err:
        raise FormatError(f"{image_path}: cannot read map image: {err}") from None
    if pixels.dtype != np.uint8:
        raise FormatError(f"{image_path}: unsupported image mode {mode} (need 8-bit grey or colour)")
    if pixels.ndim < 2 or min(pixels.shape[:2]) < 1:
        raise FormatError(f"{image_path}: image has no pixels (shape {pixels.shape})")
    return pixels


def read_ros_map(yaml_path: str | Path) -> OccupancyMap:
    """Read a ROS map_server map (YAML with image, resolution, origin, ...).

    Keys: `image` (path relative to the YAML), `resolution` (m/px), `origin`
    [x, y, yaw] of the lower-left pixel (yaw must be 0), and optional
    `negate` (0), `occupied_thresh` (0.65), `free_thresh` (0.196), `mode`
    (trinary, scale or raw). Binarised as map_server does (scale values
    1 + 98 ratio truncated, a transparent pixel unknown in scale mode), with
    one deliberate difference: the alpha channel is never averaged into the
    colour (map_server does so in trinary mode, which reads the opaque black
    walls of a grey+alpha image as unknown and transparent white as unknown).
    """
    path = as_path(yaml_path, "yaml_path")
    meta = load_map_yaml(path)
    if not isinstance(meta, dict):
        raise _yaml_error(path, "expected a mapping with keys image, resolution, origin")
    for key in _REQUIRED_KEYS:
        if key not in meta:
            raise _yaml_error(path, f"missing key '{key}' (a ROS map YAML needs {', '.join(_REQUIRED_KEYS)})")
    _warn_unknown_keys(meta, path)
    resolution = _number(meta, "resolution", path)
    if not MIN_MAP_RESOLUTION <= resolution <= MAX_MAP_RESOLUTION:
        raise _yaml_error(
            path,
            f"resolution must be positive metres per pixel, from {MIN_MAP_RESOLUTION:g} to {MAX_MAP_RESOLUTION:g}, "
            f"got {resolution:.6g}",
        )
    origin = meta["origin"]
    if not isinstance(origin, (list, tuple)) or len(origin) not in (2, 3):
        raise _yaml_error(path, f"origin must be a list [x, y, yaw], got {show(origin)}")
    if not all(_finite(v) for v in origin):
        raise _yaml_error(path, f"origin entries must be finite numbers, got {show(origin)}")
    if len(origin) == 3 and origin[2] != 0:
        raise _yaml_error(path, f"origin yaw {origin[2]} is not supported: rotated maps cannot be gridded axis-aligned")
    negate = meta.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise _yaml_error(path, f"negate must be 0 or 1, got {show(negate)}")
    occ_th = _number(meta, "occupied_thresh", path, 0.65)
    free_th = _number(meta, "free_thresh", path, 0.196)
    if not 0 <= free_th < occ_th <= 1:
        raise _yaml_error(path, f"need 0 <= free_thresh < occupied_thresh <= 1, got {free_th} and {occ_th}")
    mode = meta.get("mode", "trinary")
    if mode not in _MODES:
        raise _yaml_error(path, f"mode must be one of {', '.join(_MODES)}, got {show(mode)}")
    if not isinstance(meta["image"], str) or not meta["image"]:
        raise _yaml_error(path, f"image must be a file name, got {show(meta['image'])}")
    image_path = path.parent / meta["image"]
    regular_file(image_path, f"map image (named by {path})")
    pixels = _read_image(image_path, path)
    values = _occupancy_from_pixels(pixels, bool(negate), occ_th, free_th, mode)
    try:
        grid = Grid((float(origin[0]), float(origin[1])), resolution, values.shape)
    except ValueError as err:
        raise _yaml_error(path, f"{err} (origin {show(origin)}, resolution {resolution:.6g} m/px)") from None
    return OccupancyMap(np.flipud(values), grid)


def map_image_path(yaml_path: str | Path) -> Path | None:
    """The image a ROS map YAML names, or None when the YAML cannot say (`read_ros_map` explains why)."""
    path = as_path(yaml_path, "yaml_path")
    try:
        meta = load_map_yaml(path)
    except FormatError:
        return None
    image = meta.get("image") if isinstance(meta, dict) else None
    return path.parent / image if isinstance(image, str) and image else None


def write_ros_map(occupancy: OccupancyMap, yaml_path: str | Path, image_name: str | None = None) -> Path:
    """Write a map as map_saver does: PGM (0 occupied, 254 free, 205 unknown) + YAML, trinary; a map with
    values between free and occupied (1..99, a "scale" map's) in mode raw (each pixel its value, 255 unknown),
    so that they read back as they were.

    Returns the YAML path. Both files are written atomically, together.
    """
    if not isinstance(occupancy, OccupancyMap):
        raise FormatError(f"write_ros_map: occupancy must be an OccupancyMap, got {type(occupancy).__name__}")
    if not isinstance(yaml_path, (str, os.PathLike)):
        raise FormatError(f"write_ros_map: yaml_path: a file name, got {type(yaml_path).__name__}")
    yaml_path = as_path(yaml_path, "yaml_path")
    if image_name is not None and (not isinstance(image_name, str) or Path(image_name).name != image_name):
        raise FormatError(f"write_ros_map: image_name must be a file name beside the YAML, got {image_name!r:.60}")
    image_name = image_name or yaml_path.with_suffix(".pgm").name
    image_path = yaml_path.parent / image_name
    if image_path.suffix.lower() not in (".pgm", ".png"):
        raise FormatError(f"write_ros_map: image {image_name} must end in .pgm or .png")
    if image_path == yaml_path or yaml_path.is_dir():
        raise FormatError(f"write_ros_map: {yaml_path}: the YAML needs a file name of its own, beside the image")
    values = np.flipud(occupancy.values)
    graded = bool(((values > FREE) & (values < OCCUPIED)).any())
    if graded:
        pixels = np.where(values == UNKNOWN, 255, values).astype(np.uint8)
    else:
        pixels = np.full(values.shape, 205, dtype=np.uint8)
        pixels[values == FREE] = 254
        pixels[values == OCCUPIED] = 0
    meta = {
        "image": image_name,
        "mode": "raw" if graded else "trinary",
        "resolution": occupancy.resolution,
        "origin": [occupancy.origin[0], occupancy.origin[1], 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    # Both temporaries are written before either is renamed: an interruption leaves neither file.
    with atomic_path(image_path) as image_tmp, atomic_path(yaml_path) as yaml_tmp:
        Image.fromarray(pixels, mode="L").save(image_tmp, format=image_path.suffix[1:].upper().replace("PGM", "PPM"))
        yaml_tmp.write_text(yaml.safe_dump(meta, sort_keys=False))
    return yaml_path
