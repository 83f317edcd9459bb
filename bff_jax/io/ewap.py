"""The ETH walking-pedestrian scenes (EWAP): obsmat tracks and obstacle maps in the world frame.

Each scene folder holds obsmat.txt (frame, id, x, z, y, vx, vz, vy; metres, m/s),
H.txt (image (row, col, 1) -> world (x, y, 1)) and map.png (obstacles bright,
in image pixels). Tracks come from obsmat.txt; the occupancy map is map.png
brought to the world frame through H, since it carries every annotated
obstacle at pixel detail (map.xml holds only a few outline segments and
circles). Ground outside the camera's view is marked unknown (-1).
"""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
from PIL import Image

from bff_jax._checks import real_array, scalar
from bff_jax._files import as_path, regular_file, text_lines
from bff_jax.errors import FormatError, InputError
from bff_jax.grid import Grid
from bff_jax.io.maps import FREE, OCCUPIED, UNKNOWN, OccupancyMap
from bff_jax.io.tracks import Tracks
from bff_jax.trajectories import median_interval, motion_angles_from_positions, person_steps

SCENES = ("seq_eth", "seq_hotel")
SCENE_NAMES = tuple(s.removeprefix("seq_") for s in SCENES)  # "eth", "hotel"
FILES = ("obsmat.txt", "H.txt", "map.png")
ANNOTATION_PERIOD_S = 0.4  # 2.5 fps
OBSMAT_COLUMNS = 8
MIN_CONDITION_RECIPROCAL = 1e-12


@dataclasses.dataclass(frozen=True)
class Scene:
    name: str
    tracks: Tracks
    occupancy: OccupancyMap
    homography: np.ndarray


def scene_dir(data_dir: str | Path, name: str) -> Path:
    """The scene's folder, with every needed file checked."""
    folder = Path(data_dir) / name
    if not folder.is_dir():
        raise FormatError(f"{folder}: no such EWAP scene folder (expected {', '.join(SCENES)} under {data_dir})")
    for f in FILES:
        if not (folder / f).is_file():
            raise FormatError(f"{folder}: missing {f} (an EWAP scene needs {', '.join(FILES)})")
    return folder


def read_obsmat(path: str | Path) -> Tracks:
    """All observations of an obsmat.txt, in file order.

    Time is frame / (frames per annotation step) * 0.4 s. The motion angle
    points to the person's next position (the last one from the previous);
    where that is undefined (a person standing still, or seen once) it comes
    from the stored velocity, and is NaN when that is zero too: use
    `moving(tracks)` before counting.
    """
    path = as_path(path)
    regular_file(path, "obsmat file")
    rows = []
    for line_no, line in enumerate(text_lines(path, "an obsmat.txt"), 1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) != OBSMAT_COLUMNS:
            raise FormatError(f"{path}, line {line_no}: expected {OBSMAT_COLUMNS} numbers, found {len(fields)}")
        try:
            rows.append([float(v) for v in fields])
        except ValueError:
            raise FormatError(f"{path}, line {line_no}: non-numeric field in {line.strip()[:120]!r}") from None
    if not rows:
        raise FormatError(f"{path}: no observations")
    a = np.asarray(rows)
    if not np.all(np.isfinite(a)):
        bad = int(np.argmax(~np.all(np.isfinite(a), axis=1))) + 1
        raise FormatError(f"{path}: non-finite values (first in data row {bad})")
    ids = a[:, 1]
    whole = (ids == np.round(ids)) & (np.abs(ids) < 2**53)
    if not whole.all():
        raise FormatError(
            f"{path}, data row {int(np.argmin(whole)) + 1}: person id {float(ids[~whole][0])!r} is no whole number"
        )
    frame, pid, x, y, vx, vy = a[:, 0], ids.astype(np.int64), a[:, 2], a[:, 4], a[:, 5], a[:, 7]
    step = median_interval(pid, frame)
    order, same = person_steps(pid, frame)
    gaps = np.diff(frame[order])[same]
    odd = int(np.count_nonzero((gaps > 0) & (gaps != step)))
    if odd > 0.1 * max(gaps.size, 1):
        warnings.warn(
            f"{path}: {odd:,} of {gaps.size:,} steps between a person's rows are not the median {step:g} frames "
            f"taken as {ANNOTATION_PERIOD_S:g} s: the file mixes annotation rates (times may be scaled wrongly)",
            stacklevel=2,
        )
    time = frame / step * ANNOTATION_PERIOD_S
    angle = motion_angles_from_positions(pid, time, x, y)
    from_velocity = np.where((vx != 0) | (vy != 0), np.arctan2(vy, vx), np.nan)
    angle = np.where(np.isfinite(angle), angle, from_velocity)
    return Tracks(time=time, person_id=pid, x=x, y=y, velocity=np.hypot(vx, vy), motion_angle=angle)


def moving(tracks: Tracks) -> Tracks:
    """The observations with a defined motion angle; the others are counted in n_dropped."""
    ok = np.isfinite(tracks.motion_angle)
    kept = tracks[ok]
    return dataclasses.replace(kept, n_dropped=tracks.n_dropped + int((~ok).sum()))


def read_homography(path: str | Path) -> np.ndarray:
    """The 3x3 image-to-world homography, rejected when singular."""
    path = as_path(path)
    regular_file(path, "homography file")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # an empty file: refused below, not warned about
            h = np.loadtxt(path, ndmin=2)
    except (ValueError, UnicodeDecodeError) as err:
        raise FormatError(f"{path}: not a 3x3 matrix of numbers: {err}") from None
    if h.shape != (3, 3) or not np.all(np.isfinite(h)):
        raise FormatError(f"{path}: expected a finite 3x3 homography, got shape {h.shape}")
    if 1.0 / np.linalg.cond(h) < MIN_CONDITION_RECIPROCAL:
        raise FormatError(
            f"{path}: the homography is singular (condition number {np.linalg.cond(h):.3g}), it cannot be inverted"
        )
    return h


def image_to_world(h: np.ndarray, row, col) -> tuple[np.ndarray, np.ndarray]:
    p = h @ np.stack([np.asarray(row, float), np.asarray(col, float), np.ones(np.shape(row))]).reshape(3, -1)
    return (p[0] / p[2]).reshape(np.shape(row)), (p[1] / p[2]).reshape(np.shape(row))


def world_to_image(h: np.ndarray, x, y) -> tuple[np.ndarray, np.ndarray]:
    """Image (row, col) of world points (x, y): the inverse of `image_to_world` under the homography h (3 x 3)."""
    h = real_array(h, "h", shape=(3, 3))
    x, y = real_array(x, "x", finite=False), real_array(y, "y", finite=False)
    if x.shape != y.shape:
        raise InputError(f"x, y: must have one shape, got {x.shape} and {y.shape}")
    try:
        inv = np.linalg.inv(h)
    except np.linalg.LinAlgError:
        raise InputError("h: the homography is singular (no inverse): not a camera's image-to-world map") from None
    p = inv @ np.stack([np.ravel(x), np.ravel(y), np.ones(np.size(x))])
    return (p[0] / p[2]).reshape(np.shape(x)), (p[1] / p[2]).reshape(np.shape(x))


def _pixel_size(resolution) -> float:
    return scalar(resolution, "resolution", lambda v: 1e-3 <= v <= 10, "the map's metres per pixel, 0.001 to 10")


def world_occupancy(
    map_png: str | Path, h: np.ndarray, resolution: float = 0.05, margin: float = 1.0, tracks: Tracks | None = None
) -> OccupancyMap:
    """map.png resampled to a world-frame grid (nearest image pixel per world pixel centre).

    The map covers the camera's ground footprint (and the tracks, if given)
    plus `margin` metres. Bright image pixels are occupied, dark ones free;
    world pixels whose centre falls outside the image are unknown.
    """
    resolution = _pixel_size(resolution)
    margin = scalar(margin, "margin", lambda v: 0 <= v <= 1e4, "metres from 0 to 10,000")
    path = Path(map_png)
    try:
        with Image.open(path) as img:
            pixels = np.asarray(img.convert("L"))
    except (OSError, ValueError) as err:
        raise FormatError(f"{path}: cannot read the obstacle image: {err}") from None
    rows, cols = pixels.shape
    corner_r = np.array([0, 0, rows - 1, rows - 1], float)
    corner_c = np.array([0, cols - 1, 0, cols - 1], float)
    wx, wy = image_to_world(h, corner_r, corner_c)
    if tracks is not None:
        wx, wy = np.concatenate([wx, tracks.x]), np.concatenate([wy, tracks.y])
    x0 = round(float(np.floor((wx.min() - margin) / resolution)) * resolution, 6)
    y0 = round(float(np.floor((wy.min() - margin) / resolution)) * resolution, 6)
    grid = Grid.covering(x0, y0, wx.max() + margin, wy.max() + margin, resolution)
    cx, cy = grid.cell_centres()
    ir, ic = world_to_image(h, cx, cy)
    ir, ic = np.round(ir).astype(np.int64), np.round(ic).astype(np.int64)
    inside = (ir >= 0) & (ir < rows) & (ic >= 0) & (ic < cols)
    values = np.full(grid.shape, UNKNOWN, np.int8)
    obstacle = pixels[np.clip(ir, 0, rows - 1), np.clip(ic, 0, cols - 1)] > 0
    values[inside] = np.where(obstacle[inside], OCCUPIED, FREE)
    return OccupancyMap(values, grid)


def load_scene(data_dir: str | Path, name: str, resolution: float = 0.05) -> Scene:
    """The scene in `data_dir`/`name`: its tracks and its world-frame map of `resolution`-metre pixels."""
    _pixel_size(resolution)  # before the files are read
    folder = scene_dir(data_dir, name)
    tracks = read_obsmat(folder / "obsmat.txt")
    h = read_homography(folder / "H.txt")
    return Scene(name, tracks, world_occupancy(folder / "map.png", h, resolution, tracks=tracks), h)
