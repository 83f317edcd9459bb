"""Procedural floor plans: six families of buildings, each drawn from a seeded generator.

Every family returns a `FloorPlan` in metres with its map's lower-left corner
at (0, 0): the walkable area (walls and furniture are holes or outside),
entrances, rooms people come out of and go into (`shops`), places they stop
by (`browse`) and queues. `generate(family, seed)` draws one plan and redraws
(counting the tries) until `validity.check_plan` accepts it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import shapely
from shapely.affinity import rotate, translate
from shapely.geometry import Point, Polygon, box

from bff_jax.errors import InputError
from bff_jax.scenes.plans import FloorPlan

Points = dict[str, tuple[float, float]]
MARGIN = 1.0  # occupied metres around the building on the map
MAX_TRIES = 50


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _obstacle(rng, x: float, y: float, size: float) -> Polygon:
    """A pillar, planter or box about `size` across centred on (x, y): round or square."""
    if rng.random() < 0.5:
        return Point(x, y).buffer(size / 2, quad_segs=8)
    return box(x - size / 2, y - size / 2, x + size / 2, y + size / 2)


def _rooms_along(
    rng, x0: float, x1: float, y_wall: float, side: int, depth: float, wall: float, doors: tuple[float, float], tag: str
) -> tuple[list[Polygon], Points, Points]:
    """Rooms in a row along a wall at y = y_wall, on its north (side 1) or south (side -1).

    Returns the room and door polygons, a point inside each room by its door
    (people come out and go in there), and a point in front of each door
    (a shop window).
    """
    regions: list[Polygon] = []
    inside: Points = {}
    front: Points = {}
    x = x0 + _u(rng, 0, 1.5)
    i = 0
    while True:
        width = _u(rng, 3.5, 9.0)
        if x + width > x1:
            break
        if rng.random() < 0.9:
            far = y_wall + side * (wall + depth)
            near = y_wall + side * wall
            regions.append(box(x + wall / 2, min(near, far), x + width - wall / 2, max(near, far)))
            door = min(_u(rng, *doors), width - wall - 0.6)
            dx = x + wall / 2 + 0.3 + _u(rng, 0, max(0.0, width - wall - 0.6 - door))
            regions.append(box(dx, min(y_wall, near) - 0.05, dx + door, max(y_wall, near) + 0.05))
            inside[f"{tag}{i}"] = (dx + door / 2, near + side * 1.0)
            front[f"window-{tag}{i}"] = (dx + door / 2, y_wall - side * 1.2)
            i += 1
        x += width
    return regions, inside, front


def _lane(rng: np.random.Generator, length, width, wall, depth):
    """(length, width, wall, depth, y0, regions, entrances) of a lane along x, rooms of `depth` on both sides
    behind walls of `wall` metres, entered at both ends; each argument a (low, high) range in metres drawn from."""
    length_m, width_m = _u(rng, *length), _u(rng, *width)
    wall_m, depth_m = _u(rng, *wall), _u(rng, *depth)
    y0 = depth_m + wall_m
    regions = [box(0, y0, length_m, y0 + width_m)]
    entrances = {"west": box(0, y0, 1, y0 + width_m), "east": box(length_m - 1, y0, length_m, y0 + width_m)}
    return length_m, width_m, wall_m, depth_m, y0, regions, entrances


def corridors(rng: np.random.Generator) -> FloorPlan:
    """Offices or a school: a corridor lined with rooms behind doors, often crossed by a second one."""
    length, width, wall, depth, y0, regions, entrances = _lane(rng, (30, 90), (1.8, 4.0), (0.1, 0.5), (4, 8))
    branch = None
    if rng.random() < 0.6:
        xb, ext = _u(rng, 0.3, 0.7) * length, _u(rng, 3, 10)
        top = 2 * y0 + width
        branch = box(xb, -ext, xb + width, top + ext)
        regions.append(branch)
        entrances |= {
            "south": box(xb, -ext, xb + width, 1 - ext),
            "north": box(xb, top + ext - 1, xb + width, top + ext),
        }
    shops: Points = {}
    browse: Points = {}
    for side, y_wall, tag in ((-1, y0, "s"), (1, y0 + width, "n")):
        rooms, inside, front = _rooms_along(rng, 0, length, y_wall, side, depth, wall, (0.9, 2.0), tag)
        for poly in rooms:
            if branch is None or not poly.intersects(branch.buffer(wall + 0.3)):
                regions.append(poly)
        kept = shapely.union_all(regions)
        shops |= {k: p for k, p in inside.items() if kept.contains(Point(p).buffer(0.4))}
        browse |= {k: p for k, p in front.items() if rng.random() < 0.3}
    for j in range(int(rng.integers(1, 4))):
        browse[f"board-{j}"] = (_u(rng, 2, length - 2), y0 + width / 2)
    return _finish(rng, "corridors", shapely.union_all(regions), [], entrances, shops, browse)


def hall(rng: np.random.Generator) -> FloorPlan:
    """An open hall (foyer, food court): pillars, kiosks, counters along the walls, doors through thick walls."""
    w = _u(rng, 20, 60)
    h = _u(rng, 15, min(w, 45))
    regions = [box(0, 0, w, h)]
    obstacles: list[Polygon] = []
    if rng.random() < 0.8:
        step, size = _u(rng, 5, 10), _u(rng, 0.5, 1.2)
        for x in np.arange(_u(rng, 3, step), w - 3, step):
            for y in np.arange(_u(rng, 3, step), h - 3, step):
                obstacles.append(_obstacle(rng, float(x), float(y), size))
    browse: Points = {}
    for j in range(int(rng.integers(0, 5))):
        kw, kh = _u(rng, 1.5, 4), _u(rng, 1, 3)
        x, y = _u(rng, 4, w - 4 - kw), _u(rng, 4, h - 4 - kh)
        kiosk = box(x, y, x + kw, y + kh)
        if not any(kiosk.buffer(1.5).intersects(o) for o in obstacles):
            obstacles.append(kiosk)
            browse[f"kiosk-{j}"] = (x + kw / 2, y - 0.9)
    entrances, stubs = _doors_in_walls(rng, w, h, int(rng.integers(2, 5)), (1.5, 5.0))
    regions += stubs
    shops = _along_walls(rng, w, h, int(rng.integers(2, 8)), "counter")
    queues = {}
    if rng.random() < 0.5:
        queues["counter-queue"] = _queue_line(rng, w, h)
    return _finish(rng, "hall", shapely.union_all(regions), obstacles, entrances, shops, browse, queues)


def street(rng: np.random.Generator) -> FloorPlan:
    """A shop street or mall arcade: shops with wide doors on both sides, benches and planters, side passages."""
    length, width, wall, depth, y0, regions, entrances = _lane(rng, (40, 120), (5, 14), (0.15, 0.5), (4, 9))
    passages = []
    for j in range(int(rng.integers(0, 3))):
        x, pw, ext = _u(rng, 0.2, 0.8) * length, _u(rng, 2.5, 5), _u(rng, 2, 6)
        if rng.random() < 0.5:
            p = box(x, y0 + width - 0.05, x + pw, y0 + width + wall + depth + ext)
            entrances[f"passage-{j}"] = box(x, p.bounds[3] - 1, x + pw, p.bounds[3])
        else:
            p = box(x, -ext, x + pw, y0 + 0.05)
            entrances[f"passage-{j}"] = box(x, -ext, x + pw, 1 - ext)
        passages.append(p)
    regions += passages
    shops: Points = {}
    browse: Points = {}
    blocked = shapely.union_all(passages).buffer(wall + 0.3) if passages else None
    for side, y_wall, tag in ((-1, y0, "s"), (1, y0 + width, "n")):
        rooms, inside, front = _rooms_along(rng, 0, length, y_wall, side, depth, wall, (1.5, 4.0), tag)
        regions += [r for r in rooms if blocked is None or not r.intersects(blocked)]
        kept = shapely.union_all(regions)
        shops |= {k: p for k, p in inside.items() if kept.contains(Point(p).buffer(0.4))}
        browse |= {k: p for k, p in front.items() if rng.random() < 0.5}
    obstacles = []
    x = _u(rng, 4, 15)
    while x < length - 4:
        if width > 6 and rng.random() < 0.7:
            obstacles.append(_obstacle(rng, x, y0 + width / 2 + _u(rng, -1, 1), _u(rng, 0.8, min(3.0, width - 5))))
        x += _u(rng, 8, 20)
    return _finish(rng, "street", shapely.union_all(regions), obstacles, entrances, shops, browse)


def reading_room(rng: np.random.Generator) -> FloorPlan:
    """A library or open-plan office behind a corridor: shelf rows with aisles or desk rows, tables, a help desk."""
    w, h = _u(rng, 20, 50), _u(rng, 14, 35)
    cw, wall = _u(rng, 2, 4), _u(rng, 0.15, 0.5)
    y_room = cw + wall
    regions = [box(0, 0, w, cw), box(0.5, y_room, w - 0.5, y_room + h)]
    for _ in range(int(rng.integers(1, 4))):
        dw = _u(rng, 1.0, 2.5)
        x = _u(rng, 1.5, w - 1.5 - dw)
        regions.append(box(x, cw - 0.05, x + dw, y_room + 0.05))
    entrances = {"west": box(0, 0, 1, cw), "east": box(w - 1, 0, w, cw)}
    if rng.random() < 0.5:
        x = _u(rng, 3, w - 6)
        regions.append(box(x, -3, x + 2.5, 0.05))
        entrances["stairs"] = box(x, -3, x + 2.5, -2)
    obstacles: list[Polygon] = []
    browse: Points = {}
    shops: Points = {}
    split = _u(rng, 0.4, 0.7) * w
    y_lo, y_hi = y_room + 2.5, y_room + h - 2
    if rng.random() < 0.5:
        length, thick, aisle = _u(rng, 4, 9), _u(rng, 0.4, 0.8), _u(rng, 1.2, 2.2)
        x = 2.0
        i = 0
        while x + thick < split - 1:
            y = y_lo
            while y + length < y_hi:
                obstacles.append(box(x, y, x + thick, y + length))
                browse[f"aisle-{i}"] = (x + thick + aisle / 2, y + length / 2)
                i += 1
                y += length + _u(rng, 1.5, 3)
            x += thick + aisle
    else:
        dw, dd, gap = _u(rng, 1.2, 1.8), _u(rng, 0.6, 0.9), _u(rng, 1.4, 2.2)
        i = 0
        for x in np.arange(2.0, split - dw - 1, dw + gap):
            for y in np.arange(y_lo, y_hi - 2 * dd, 2 * dd + gap):
                obstacles.append(box(float(x), float(y), float(x) + dw, float(y) + 2 * dd))
                shops[f"desk-{i}"] = (float(x) + dw / 2, float(y) - 0.45)
                i += 1
    tw, td, gap = _u(rng, 1.2, 2.0), _u(rng, 1.6, 3.0), _u(rng, 1.8, 3.0)
    i = 0
    for x in np.arange(split + 1.5, w - 2 - tw, tw + gap):
        for y in np.arange(y_lo, y_hi - td, td + gap):
            obstacles.append(box(float(x), float(y), float(x) + tw, float(y) + td))
            shops[f"seat-{i}"] = (float(x) - 0.45, float(y) + td / 2)
            i += 1
    desk_x = _u(rng, 2, w - 6)
    obstacles.append(box(desk_x, y_room + 0.8, desk_x + 3, y_room + 1.6))
    browse["help-desk"] = (desk_x + 1.5, y_room + 2.1)
    return _finish(rng, "reading_room", shapely.union_all(regions), obstacles, entrances, shops, browse)


def station(rng: np.random.Generator) -> FloorPlan:
    """A station: a concourse with ticket machines and a line of gates, platforms between tracks behind it."""
    w, d = _u(rng, 40, 100), _u(rng, 12, 25)
    n_platforms = int(rng.integers(2, 5))
    pw, track = _u(rng, 4, 8), _u(rng, 4, 8)
    length = _u(rng, 20, min(60.0, 115 - d))
    span = n_platforms * pw + (n_platforms - 1) * track
    if span > w - 4:
        w = span + 4
    x_first = _u(rng, 2, w - span - 2)
    regions = [box(0, 0, w, d)]
    obstacles: list[Polygon] = []
    shops: Points = {}
    browse: Points = {}
    for p in range(n_platforms):
        x = x_first + p * (pw + track)
        regions.append(box(x, d - 0.05, x + pw, d + length))
        for j, y in enumerate(np.arange(d + 4, d + length - 2, _u(rng, 6, 12))):
            if rng.random() < 0.7:
                obstacles.append(_obstacle(rng, x + pw / 2, float(y), _u(rng, 0.5, min(1.5, pw - 3))))
            edge = x + 0.6 if j % 2 else x + pw - 0.6
            shops[f"train-{p}-{j}"] = (edge, float(y) + 2.0)
    y_gates = _u(rng, 0.5, 0.7) * d
    barrier = box(0, y_gates, w, y_gates + 0.3)
    gates = []
    x = _u(rng, 2, 6)
    while x < w - 3:
        gw = _u(rng, 0.8, 1.2) if rng.random() < 0.85 else _u(rng, 1.5, 2.5)
        gates.append(box(x, y_gates - 0.05, x + gw, y_gates + 0.35))
        x += gw + _u(rng, 0.4, 4.0)
    obstacles.append(barrier.difference(shapely.union_all(gates)))
    entrances, stubs = _doors_in_walls(rng, w, d, int(rng.integers(2, 5)), (2.0, 6.0), walls=("south", "west", "east"))
    regions += stubs
    queues = {}
    for j in range(int(rng.integers(1, 4))):
        x = _u(rng, 3, w - 3)
        obstacles.append(box(x - 0.5, 0.2, x + 0.5, 0.8))
        n = int(rng.integers(5, 10))
        queues[f"tickets-{j}"] = tuple((x, 1.4 + 0.6 * i) for i in range(n) if 1.4 + 0.6 * i < y_gates - 1)
    browse["departures"] = (_u(rng, 3, w - 3), y_gates + (d - y_gates) / 2)
    plan = _finish(rng, "station", shapely.union_all(regions), obstacles, entrances, shops, browse, queues)
    return plan


def lab(rng: np.random.Generator) -> FloorPlan:
    """A lab room or small shop floor: a few free-standing obstacles, goals by the walls people walk between."""
    w, h = _u(rng, 15, 25), _u(rng, 15, 25)
    obstacles: list[Polygon] = []
    for _ in range(int(rng.integers(1, 6)) * 4):
        if len(obstacles) >= 5:
            break
        sw, sh = _u(rng, 0.8, 3.5), _u(rng, 0.8, 3.5)
        x, y = _u(rng, 3, w - 3 - sw), _u(rng, 3, h - 3 - sh)
        o = box(x, y, x + sw, y + sh) if rng.random() < 0.7 else Point(x + sw / 2, y + sh / 2).buffer(min(sw, sh) / 2)
        if not any(o.buffer(1.2).intersects(p) for p in obstacles):
            obstacles.append(o)
    entrances: dict[str, Polygon] = {}
    for j in range(int(rng.integers(3, 7))):
        x, y = _goal_by_wall(rng, w, h)
        entrances[f"goal-{j}"] = box(x - 0.6, y - 0.6, x + 0.6, y + 0.6)
    regions = [box(0, 0, w, h)]
    if rng.random() < 0.5:
        door, stubs = _doors_in_walls(rng, w, h, 1, (1.0, 2.0))
        entrances |= door
        regions += stubs
    browse = {f"spot-{j}": (_u(rng, 2, w - 2), _u(rng, 2, h - 2)) for j in range(int(rng.integers(0, 4)))}
    return _finish(rng, "lab", shapely.union_all(regions), obstacles, entrances, {}, browse, rotate_p=0.6)


FAMILIES: dict[str, Callable[[np.random.Generator], FloorPlan]] = {
    "corridors": corridors,
    "hall": hall,
    "street": street,
    "reading_room": reading_room,
    "station": station,
    "lab": lab,
}


def generate(family: str, seed: int | tuple[int, ...], name: str | None = None) -> tuple[FloorPlan, int]:
    """One valid plan of `family`, deterministic in `seed`; returns it and how many draws were rejected."""
    from bff_jax.scenes.validity import PlanError, check_plan

    if family not in FAMILIES:
        raise InputError(f"family: must be one of {', '.join(FAMILIES)}, got {family!r}")
    rng = np.random.default_rng(seed)
    errors = []
    for tries in range(MAX_TRIES):
        plan = FAMILIES[family](rng)
        if name is not None:
            plan = _renamed(plan, name)
        try:
            check_plan(plan)
        except PlanError as e:
            errors.append(str(e))
            continue
        return plan, tries
    raise RuntimeError(f"{family} seed {seed}: no valid plan in {MAX_TRIES} draws; last: {errors[-1]}")


def _renamed(plan: FloorPlan, name: str) -> FloorPlan:
    return dataclasses.replace(plan, name=name)


def _doors_in_walls(
    rng, w: float, h: float, n: int, widths: tuple[float, float], walls=("south", "north", "west", "east")
) -> tuple[dict[str, Polygon], list[Polygon]]:
    """`n` doors through walls of a w x h box, each a stub 1 to 3 m deep; the outer metre is the entrance."""
    chosen = rng.permutation(np.array(walls))[:n] if n <= len(walls) else rng.choice(np.array(walls), n)
    entrances: dict[str, Polygon] = {}
    stubs: list[Polygon] = []
    for j, wall in enumerate(chosen):
        dw, depth = _u(rng, *widths), _u(rng, 1, 3)
        along = w if wall in ("south", "north") else h
        dw = min(dw, along - 4)
        t = _u(rng, 2, along - 2 - dw)
        if wall == "south":
            stub, ent = box(t, -depth, t + dw, 0.05), box(t, -depth, t + dw, 1 - depth)
        elif wall == "north":
            stub, ent = box(t, h - 0.05, t + dw, h + depth), box(t, h + depth - 1, t + dw, h + depth)
        elif wall == "west":
            stub, ent = box(-depth, t, 0.05, t + dw), box(-depth, t, 1 - depth, t + dw)
        else:
            stub, ent = box(w - 0.05, t, w + depth, t + dw), box(w + depth - 1, t, w + depth, t + dw)
        stubs.append(stub)
        entrances[f"door-{j}-{wall}"] = ent
    return entrances, stubs


def _along_walls(rng, w: float, h: float, n: int, tag: str) -> Points:
    """`n` points 0.8 m inside the walls of a w x h box."""
    out: Points = {}
    for j in range(n):
        x, y = _goal_by_wall(rng, w, h, inset=0.8)
        out[f"{tag}-{j}"] = (x, y)
    return out


def _goal_by_wall(rng, w: float, h: float, inset: float = 1.2) -> tuple[float, float]:
    wall = int(rng.integers(0, 4))
    t = _u(rng, 0.15, 0.85)
    return [(t * w, inset), (t * w, h - inset), (inset, t * h), (w - inset, t * h)][wall]


def _queue_line(rng, w: float, h: float) -> tuple[tuple[float, float], ...]:
    """A line of waiting positions 0.6 m apart, from a point by a wall into the room."""
    x, y = _goal_by_wall(rng, w, h, inset=0.9)
    cx, cy = w / 2 - x, h / 2 - y
    norm = math.hypot(cx, cy)
    n = int(rng.integers(6, 11))
    return tuple((x + 0.6 * i * cx / norm, y + 0.6 * i * cy / norm) for i in range(n))


def _finish(
    rng,
    family: str,
    area,
    obstacles: list,
    entrances: dict[str, Polygon],
    shops: Points,
    browse: Points,
    queues: dict | None = None,
    rotate_p: float = 0.25,
) -> FloorPlan:
    """Subtract the obstacles, maybe turn the building by a random angle, and move it to a 1 m margin from (0, 0)."""
    queues = queues or {}
    walkable = area.difference(shapely.union_all(obstacles)) if obstacles else area
    angle = _u(rng, 10, 80) if rng.random() < rotate_p else 0.0

    def turn(g):
        return rotate(g, angle, origin=(0, 0)) if angle else g

    def turn_xy(p):
        if not angle:
            return p
        a = math.radians(angle)
        return (p[0] * math.cos(a) - p[1] * math.sin(a), p[0] * math.sin(a) + p[1] * math.cos(a))

    walkable = turn(walkable)
    x0, y0, x1, y1 = walkable.bounds
    dx, dy = MARGIN - x0, MARGIN - y0

    def move(p):
        q = turn_xy(p)
        return (q[0] + dx, q[1] + dy)

    return FloorPlan(
        name=family,
        family=family,
        walkable=translate(walkable, dx, dy),
        bounds=(0.0, 0.0, float(math.ceil(x1 - x0 + 2 * MARGIN)), float(math.ceil(y1 - y0 + 2 * MARGIN))),
        entrances={k: translate(turn(v), dx, dy) for k, v in entrances.items()},
        shops={k: move(p) for k, p in shops.items()},
        browse={k: move(p) for k, p in browse.items()},
        queues={k: tuple(move(p) for p in v) for k, v in queues.items() if len(v) >= 2},
    )
