"""Procedural floor plans: deterministic, walkable as one piece, destinations reachable, valid ROS maps."""

import dataclasses

import numpy as np
import pytest
from helpers import ON_CI

if ON_CI:
    import shapely
else:
    shapely = pytest.importorskip("shapely", reason="scenes extra not installed (make scenes-deps)")

from shapely.geometry import Point, box

from bff_jax.io.maps import OccupancyMap
from bff_jax.scenes import generator, plans
from bff_jax.scenes.validity import CLEARANCE, PlanError, check_map, check_plan

SEEDS = range(4)


def plan_key(plan):
    """Everything a plan holds, comparable."""
    return (
        plan.walkable.wkb,
        plan.bounds,
        {k: v.wkb for k, v in plan.entrances.items()},
        plan.shops,
        plan.browse,
        plan.queues,
    )


@pytest.mark.parametrize("family", sorted(generator.FAMILIES))
def test_plans_are_deterministic_in_the_seed(family):
    a, tries_a = generator.generate(family, (7, 1))
    b, tries_b = generator.generate(family, (7, 1))
    c, _ = generator.generate(family, (7, 2))
    assert plan_key(a) == plan_key(b) and tries_a == tries_b
    assert plan_key(a) != plan_key(c)
    assert a.family == family


@pytest.mark.parametrize("family", sorted(generator.FAMILIES))
@pytest.mark.parametrize("seed", SEEDS)
def test_plans_are_valid_buildings_with_valid_maps(family, seed):
    plan, _ = generator.generate(family, seed)
    check_plan(plan)
    x0, y0, x1, y1 = plan.bounds
    assert (x0, y0) == (0.0, 0.0) and 15 <= max(x1, y1) <= 120
    core = plan.walkable.buffer(-CLEARANCE)
    assert isinstance(plan.walkable, shapely.Polygon)
    main = max(getattr(core, "geoms", [core]), key=lambda p: p.area)
    for name, p in {**plan.shops, **plan.browse}.items():
        assert main.contains(Point(p)), name
    for name, e in plan.entrances.items():
        assert e.intersection(main).area > 0.1, name
    occupancy = plans.rasterize(plan)
    assert occupancy.values.shape == (round(y1 / 0.05), round(x1 / 0.05))
    assert check_map(occupancy, plan.name) <= 0.01 * (occupancy.values == 0).sum()
    free = (occupancy.values == 0).sum() * 0.05**2
    assert free == pytest.approx(plan.area_m2, rel=0.03)


def test_families_differ_in_what_they_hold():
    stations = [generator.generate("station", s)[0] for s in SEEDS]
    assert all(p.queues for p in stations)
    labs = [generator.generate("lab", s)[0] for s in SEEDS]
    assert all(not p.shops and len(p.entrances) >= 3 for p in labs)
    assert all(max(p.bounds[2:]) <= 40 for p in labs)


def simple_plan(**kw):
    walkable = box(1, 1, 20, 16)
    fields = dict(
        name="test",
        walkable=walkable,
        bounds=(0.0, 0.0, 21.0, 17.0),
        entrances={"w": box(1, 5, 2, 8), "e": box(19, 5, 20, 8)},
        shops={},
        browse={"mid": (10.0, 8.0)},
    )
    return plans.FloorPlan(**{**fields, **kw})


def test_check_plan_rejects_unwalkable_plans():
    check_plan(simple_plan())
    two_pieces = shapely.union_all([box(1, 1, 9, 16), box(11, 1, 20, 16)])
    with pytest.raises(PlanError, match="2 pieces"):
        check_plan(simple_plan(walkable=two_pieces))
    # a wall across with a gap narrower than a person: the smaller west half is cut off
    walled = box(1, 1, 20, 16).difference(box(10, 1, 10.3, 15.6))
    with pytest.raises(PlanError, match="entrance 'w'"):
        check_plan(simple_plan(walkable=walled))
    with pytest.raises(PlanError, match="'pillar'"):
        check_plan(simple_plan(walkable=box(1, 1, 20, 16).difference(box(4, 4, 6, 6)), browse={"pillar": (5.0, 5.0)}))
    with pytest.raises(PlanError, match="across"):
        check_plan(simple_plan(walkable=box(1, 1, 9, 9), bounds=(0.0, 0.0, 10.0, 10.0), entrances={}))
    with pytest.raises(PlanError, match="map bounds"):
        check_plan(simple_plan(bounds=(0.0, 0.0, 18.0, 17.0)))
    with pytest.raises(PlanError, match="queue"):
        check_plan(simple_plan(queues={"queue": ((5.0, 5.0), (5.0, 30.0))}))


def test_check_map_rejects_cut_off_free_space():
    occupied = np.ones((40, 40), bool)
    occupied[2:20, 2:20] = False
    assert check_map(OccupancyMap.from_occupied(occupied), "one room") == 0
    occupied[25:38, 25:38] = False
    with pytest.raises(PlanError, match="outside the largest connected free region"):
        check_map(OccupancyMap.from_occupied(occupied), "two rooms")


def test_generate_rejects_unknown_family_and_counts_rejected_draws(monkeypatch):
    with pytest.raises(ValueError, match="family"):
        generator.generate("castle", 0)
    calls = []

    def sometimes_bad(rng):
        calls.append(1)
        plan = simple_plan()
        return plan if len(calls) > 2 else dataclasses.replace(plan, walkable=box(1, 1, 3, 3))

    monkeypatch.setitem(generator.FAMILIES, "test", sometimes_bad)
    plan, tries = generator.generate("test", 0)
    assert tries == 2 and plan.name == "test"
    monkeypatch.setitem(
        generator.FAMILIES, "never", lambda rng: dataclasses.replace(simple_plan(), walkable=box(1, 1, 3, 3))
    )
    with pytest.raises(RuntimeError, match="no valid plan"):
        generator.generate("never", 0)
