"""Checks that a floor plan can be walked and that its map is a valid ROS map."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import Point, Polygon

from bff_jax.io.maps import OccupancyMap, read_ros_map, write_ros_map
from bff_jax.scenes.plans import FloorPlan

CLEARANCE = 0.3  # metres: a person's radius with room to spare
SIZE_RANGE = (15.0, 120.0)  # metres across


class PlanError(ValueError):
    """A floor plan that people could not walk through as planned."""


def check_plan(plan: FloorPlan, clearance: float = CLEARANCE, size_range=SIZE_RANGE) -> None:
    """Raise `PlanError` unless the plan is walkable as one piece and every destination is reachable.

    Reachable means: inside the one connected piece of the walkable area that
    is left after shrinking it by `clearance`, so a person of that radius can
    walk from any destination to any other.
    """
    where = f"plan {plan.name!r}"
    walkable = plan.walkable
    if not walkable.is_valid or walkable.is_empty:
        raise PlanError(f"{where}: the walkable area is empty or not a valid polygon")
    if not isinstance(walkable, Polygon):
        raise PlanError(f"{where}: the walkable area is in {len(walkable.geoms)} pieces, not one")
    x0, y0, x1, y1 = plan.bounds
    across = max(x1 - x0, y1 - y0)
    if not size_range[0] <= across <= size_range[1]:
        raise PlanError(f"{where}: {across:.1f} m across, outside {size_range[0]:g}..{size_range[1]:g} m")
    if not shapely.box(x0, y0, x1, y1).contains(walkable):
        raise PlanError(f"{where}: the walkable area leaves the map bounds {plan.bounds}")
    core = walkable.buffer(-clearance)
    pieces = list(core.geoms) if hasattr(core, "geoms") else [core]
    if not pieces or core.is_empty:
        raise PlanError(f"{where}: nothing is left of the walkable area {clearance} m from the walls")
    main = max(pieces, key=lambda p: p.area)
    shapely.prepare(main)
    if not plan.entrances:
        raise PlanError(f"{where}: no entrances")
    for name, poly in plan.entrances.items():
        if poly.intersection(main).area < 0.1:
            raise PlanError(f"{where}: entrance {name!r} is not reachable {clearance} m from the walls")
    points = {**plan.shops, **plan.browse}
    for queue, positions in plan.queues.items():
        points |= {f"{queue}[{i}]": p for i, p in enumerate(positions)}
    for name, p in points.items():
        if not main.contains(Point(p)):
            raise PlanError(f"{where}: {name!r} at ({p[0]:.2f}, {p[1]:.2f}) is not reachable")
    if len(plan.entrances) + len(plan.shops) < 2:
        raise PlanError(f"{where}: fewer than two places to come from and go to")


def check_map(occupancy: OccupancyMap, name: str = "map") -> int:
    """Check that the map survives a ROS map_server round trip and that its free pixels are connected.

    Returns the number of free pixels outside the largest 4-connected free
    region (pixels cut off by rasterisation of thin gaps; they must be few).
    """
    from scipy import ndimage

    with tempfile.TemporaryDirectory() as tmp:
        back = read_ros_map(write_ros_map(occupancy, Path(tmp) / "map.yaml"))
    if back.values.shape != occupancy.values.shape or not np.array_equal(back.values, occupancy.values):
        raise PlanError(f"{name}: the map does not read back equal from its ROS files")
    if back.resolution != occupancy.resolution or tuple(back.origin) != tuple(occupancy.origin):
        raise PlanError(f"{name}: the ROS files change the resolution or origin")
    free = occupancy.values == 0
    labels, n = ndimage.label(free)
    if n == 0:
        raise PlanError(f"{name}: no free pixel")
    sizes = np.bincount(labels.ravel())[1:]
    cut_off = int(free.sum() - sizes.max())
    if cut_off > 0.01 * free.sum():
        raise PlanError(f"{name}: {cut_off} free pixels lie outside the largest connected free region")
    return cut_off
