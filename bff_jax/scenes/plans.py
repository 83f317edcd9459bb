"""Floor plans as shapely polygons: a mall (the ATC stand-in) and a library (the KTH stand-in)."""

from __future__ import annotations

import dataclasses

import numpy as np
import shapely
from shapely.affinity import translate
from shapely.geometry import Point, Polygon, box

from bff_jax.io.maps import OccupancyMap


@dataclasses.dataclass(frozen=True)
class FloorPlan:
    """A building: where people can walk, where they come from and go to.

    Attributes:
      name: short name.
      walkable: the free area (holes are obstacles), world metres.
      bounds: (x_min, y_min, x_max, y_max) of the map in metres.
      entrances: name -> polygon inside `walkable` where people enter and leave.
      shops: name -> (x, y) points just inside `walkable` in front of rooms
        people come out of and go into (shop doors, seats).
      browse: name -> (x, y) places people stop by on the way (shop windows,
        kiosks, shelf aisles).
      queues: name -> waiting positions, head first (ticket machines, gates,
        counters) where people line up and are served one at a time.
      family: the kind of building ("mall", "hall", "station", ...).
    """

    name: str
    walkable: Polygon
    bounds: tuple[float, float, float, float]
    entrances: dict[str, Polygon]
    shops: dict[str, tuple[float, float]]
    browse: dict[str, tuple[float, float]]
    queues: dict[str, tuple[tuple[float, float], ...]] = dataclasses.field(default_factory=dict)
    family: str = ""

    def door(self, shop: str, half: float = 0.4) -> Polygon:
        """A small square at a shop's door, the polygon people enter it through."""
        x, y = self.shops[shop]
        return box(x - half, y - half, x + half, y + half)

    @property
    def area_m2(self) -> float:
        return float(self.walkable.area)


def rasterize(plan: FloorPlan, resolution: float = 0.05) -> OccupancyMap:
    """Occupancy map of the plan: a pixel is free when its centre lies in the walkable area."""
    x0, y0, x1, y1 = plan.bounds
    cols, rows = round((x1 - x0) / resolution), round((y1 - y0) / resolution)
    xs = x0 + (np.arange(cols) + 0.5) * resolution
    ys = y0 + (np.arange(rows) + 0.5) * resolution
    xx, yy = np.meshgrid(xs, ys)
    shapely.prepare(plan.walkable)
    free = shapely.contains_xy(plan.walkable, xx, yy)
    return OccupancyMap.from_occupied(~free, origin=(x0, y0), resolution=resolution)


def _shift(geometry, dx: float, dy: float):
    return translate(geometry, dx, dy)


def _shift_points(points: dict, dx: float, dy: float) -> dict:
    return {k: (x + dx, y + dy) for k, (x, y) in points.items()}


def mall_plan(origin: tuple[float, float] = (-42.0, -40.0)) -> FloorPlan:
    """A 72 m x 52 m mall: a shop-lined east-west corridor crossing an open hall
    with pillars, kiosks and a planter, entrances on all four sides and a
    side alley of shops to the north-west."""
    corridor = box(0, 21, 72, 31)
    hall = box(24, 8, 48, 44)
    north = box(33, 44, 39, 52)
    south = box(33, 0, 39, 8)
    alley = box(8, 31, 13, 47)
    plaza = box(8, 44, 22, 49)
    area = shapely.union_all([corridor, hall, north, south, alley, plaza])
    obstacles = [
        *(box(x - 0.5, y - 0.5, x + 0.5, y + 0.5) for x in (28, 36, 44) for y in (12, 40)),
        *(Point(x, 26).buffer(0.5) for x in (6, 18, 54, 66)),
        box(29, 15, 32.5, 17.5),
        box(40, 34, 43.5, 36.5),
        Point(36, 26).buffer(2.5),
        box(12, 25.5, 14, 26.2),
        box(58, 25.8, 60, 26.5),
        box(16, 45.5, 19, 47.5),
    ]
    area = area.difference(shapely.union_all(obstacles))
    entrances = {
        "west": box(0, 22, 1.0, 30),
        "east": box(71.0, 22, 72, 30),
        "north": box(34, 51.0, 38, 52),
        "south": box(34, 0, 38, 1.0),
    }
    shops: dict[str, tuple[float, float]] = {}
    for x in (3, 9, 15, 21, 51, 57, 63, 69):
        if not 8 <= x <= 13:
            shops[f"n{x}"] = (x, 30.2)
        shops[f"s{x}"] = (x, 21.8)
    for y in (34, 38, 42):
        shops[f"aw{y}"] = (8.8, y)
        shops[f"ae{y}"] = (12.2, y)
    for x in (26, 46):
        shops[f"hall{x}n"] = (x, 43.2)
        shops[f"hall{x}s"] = (x, 8.8)
    shops["plaza"] = (21.2, 46.5)
    browse = {f"window-{k}": (x, y + (1.2 if y < 26 else -1.2)) for k, (x, y) in shops.items() if y in (21.8, 30.2)}
    browse |= {
        "kiosk-a": (30.75, 18.5),
        "kiosk-b": (41.75, 33.2),
        "planter": (36, 29.5),
        "hall-w": (25.5, 26),
        "hall-e": (46.5, 26),
        "plaza": (14, 47),
    }
    return _placed("mall", area, (72, 52), origin, entrances, shops, browse)


def library_plan(origin: tuple[float, float] = (-58.9, -30.75)) -> FloorPlan:
    """A 44 m x 30 m library: a corridor along the south with three doors, a
    reading room behind a wall with two doorways, shelves with aisles to the
    west, a help desk, and tables to the east. The default origin is the
    paper's KTH grid origin."""
    corridor = box(0, 0.6, 44, 4.4)
    stairs = box(20, 0, 23, 1.0)
    room = box(1, 4.8, 43, 29)
    doors = [box(8, 4.3, 10, 4.9), box(30, 4.3, 32, 4.9)]
    area = shapely.union_all([corridor, stairs, room, *doors])
    shelves = [box(x, y0, x + 0.6, y0 + 8) for x in np.arange(2.5, 17, 2.2) for y0 in (10.0, 20.0)]
    tables = [box(x, y, x + 1.4, y + 2.6) for x in (25, 29.5, 34, 38.5) for y in (10, 15.5, 21)]
    furniture = [
        box(17.5, 7.5, 21.5, 8.6),
        box(39.5, 26.0, 42.5, 27.2),
        Point(22.5, 17).buffer(0.4),
        Point(22.5, 24).buffer(0.4),
    ]
    area = area.difference(shapely.union_all(shelves + tables + furniture))
    entrances = {"west": box(0, 1.0, 1.0, 4.0), "east": box(43.0, 1.0, 44, 4.0), "stairs": box(20.2, 0, 22.8, 1.0)}
    shops = {}
    for i, x in enumerate((25, 29.5, 34, 38.5)):
        for j, y in enumerate((10, 15.5, 21)):
            shops[f"seat-{i}{j}w"] = (x - 0.45, y + 1.3)
            shops[f"seat-{i}{j}e"] = (x + 1.85, y + 1.3)
    aisles = [x + 1.7 for x in np.arange(2.5, 15, 2.2)]
    browse = {
        f"aisle-{i}-{half}": (float(x), y) for i, x in enumerate(aisles) for half, y in (("s", 14.0), ("n", 24.0))
    }
    browse |= {"desk": (19.5, 9.4), "lounge": (41, 25.2), "catalogue": (22.5, 12.0), "reading-n": (32, 27.5)}
    return _placed("library", area, (44, 30), origin, entrances, shops, browse)


def _placed(name: str, area, size: tuple[float, float], origin, entrances, shops, browse) -> FloorPlan:
    """A plan drawn from (0, 0), moved to `origin` (metres): its area, bounds, entrances and points."""
    dx, dy = origin
    return FloorPlan(
        name=name,
        family=name,
        walkable=_shift(area, dx, dy),
        bounds=(dx, dy, dx + size[0], dy + size[1]),
        entrances={k: _shift(v, dx, dy) for k, v in entrances.items()},
        shops=_shift_points(shops, dx, dy),
        browse=_shift_points(browse, dx, dy),
    )
