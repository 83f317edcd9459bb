"""Crowds walking through a floor plan, simulated with JuPedSim's collision-free speed model."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
from shapely.geometry import Point
from tqdm.auto import tqdm

from bff_jax.io.tracks import Tracks
from bff_jax.scenes.plans import FloorPlan
from bff_jax.trajectories import motion_angles_from_positions, speeds_from_positions

# Weidmann's free walking speed: mean 1.34 m/s, sd 0.26 m/s.
SPEED_MEAN = 1.34
SPEED_SD = 0.26
SPEED_RANGE = (0.5, 2.2)


@dataclasses.dataclass(frozen=True)
class Demand:
    """Who comes, from where, to where, over one simulated period.

    Attributes:
      duration_s: seconds during which people arrive.
      entrance_rates: entrance -> arrivals per second (Poisson).
      shop_rate: people per second coming out of shops (spread uniformly over shops).
      exit_weights: entrance -> weight of leaving through it.
      shop_weight: total weight of going into a shop instead of leaving.
      browse_probability: chance of stopping by places on the way.
      max_browse: at most this many places (uniform 1..max_browse).
      browse_weights: place name -> weight (default 1 for places not named).
      wander_probability: chance of also walking via one or two random
        points of the walkable area (people who look around, wait for
        someone, change their mind), so not everybody takes the shortest path.
    """

    duration_s: float
    entrance_rates: dict[str, float]
    shop_rate: float
    exit_weights: dict[str, float]
    shop_weight: float
    browse_probability: float = 0.4
    max_browse: int = 3
    browse_weights: dict[str, float] = dataclasses.field(default_factory=dict)
    wander_probability: float = 0.3


@dataclasses.dataclass(frozen=True)
class SimulationReport:
    people: int
    finished: int
    removed_stuck: int
    spawn_retries: int
    dropped_stationary: int


def _choose(rng, weights: dict[str, float]):
    names = sorted(weights)
    p = np.array([weights[n] for n in names], float)
    return names[rng.choice(len(names), p=p / p.sum())]


def _arrivals(rng, plan: FloorPlan, demand: Demand) -> list[tuple[float, str, str]]:
    """(time, kind, origin) of every arrival, sorted by time."""
    events = []
    for name, rate in demand.entrance_rates.items():
        if name not in plan.entrances:
            raise ValueError(f"demand: unknown entrance {name!r} for plan {plan.name}")
        n = rng.poisson(rate * demand.duration_s)
        events += [(t, "entrance", name) for t in rng.uniform(0, demand.duration_s, n)]
    n = rng.poisson(demand.shop_rate * demand.duration_s)
    shops = sorted(plan.shops)
    events += [
        (t, "shop", shops[i]) for t, i in zip(rng.uniform(0, demand.duration_s, n), rng.integers(0, len(shops), n))
    ]
    return sorted(events)


def _spawn_point(rng, plan: FloorPlan, kind: str, origin: str) -> tuple[float, float]:
    if kind == "shop":
        x, y = plan.shops[origin]
        return x + rng.uniform(-0.3, 0.3), y + rng.uniform(-0.3, 0.3)
    x0, y0, x1, y1 = plan.entrances[origin].bounds
    return rng.uniform(x0 + 0.25, x1 - 0.25), rng.uniform(y0 + 0.25, y1 - 0.25)


def simulate(
    plan: FloorPlan,
    demand: Demand,
    seed: int,
    dt: float = 0.05,
    sample_period: float = 0.2,
    max_age_s: float = 400.0,
    progress: bool = True,
) -> tuple[Tracks, SimulationReport]:
    """Simulate the demand through the plan and record everybody's position.

    Each person gets a journey: optional browsing waypoints, then an exit
    (an entrance, or a shop door). Positions are sampled every
    `sample_period` seconds; motion angles and speeds come from consecutive
    samples. People stuck longer than `max_age_s` are removed and counted.

    Returns:
      Tracks in time order (x, y metres), and a report of the counts.
    """
    import jupedsim as jps

    rng = np.random.default_rng(seed)
    sim = jps.Simulation(model=jps.CollisionFreeSpeedModel(), geometry=plan.walkable, dt=dt)
    exits = {name: sim.add_exit_stage(poly) for name, poly in plan.entrances.items()}
    exits |= {f"shop:{name}": sim.add_exit_stage(plan.door(name)) for name in plan.shops}
    waypoints = {name: sim.add_waypoint_stage(xy, 1.0) for name, xy in plan.browse.items()}
    browse_weights = {name: demand.browse_weights.get(name, 1.0) for name in plan.browse}
    exit_weights = dict(demand.exit_weights)
    shop_names = sorted(plan.shops)
    for name in shop_names:
        exit_weights[f"shop:{name}"] = demand.shop_weight / len(shop_names)

    arrivals = _arrivals(rng, plan, demand)
    pending: list[tuple[float, str, str]] = []
    born: dict[int, float] = {}
    samples: dict[str, list[float]] = {"time": [], "person_id": [], "x": [], "y": []}
    every = max(1, round(sample_period / dt))
    retries = stuck = 0
    steps = int(np.ceil((demand.duration_s + max_age_s) / dt))
    next_arrival = 0
    bar = tqdm(range(steps), desc=f"simulating {plan.name}", unit="step", disable=not progress, mininterval=1.0)
    for step in bar:
        now = step * dt
        while next_arrival < len(arrivals) and arrivals[next_arrival][0] <= now:
            pending.append(arrivals[next_arrival])
            next_arrival += 1
        still_pending = []
        for event in pending:
            _, kind, origin = event
            agent = _add_person(
                sim, jps, rng, plan, kind, origin, exits, waypoints, exit_weights, browse_weights, demand
            )
            if agent is None:
                still_pending.append(event)
                retries += 1
            else:
                born[agent] = now
        pending = still_pending
        if step % every == 0:
            for agent in sim.agents():
                x, y = agent.position
                samples["time"].append(now)
                samples["person_id"].append(agent.id)
                samples["x"].append(x)
                samples["y"].append(y)
                if now - born[agent.id] > max_age_s:
                    sim.mark_agent_for_removal(agent.id)
                    stuck += 1
            bar.set_postfix(people=len(born), walking=sim.agent_count(), refresh=False)
        sim.iterate()
        if next_arrival == len(arrivals) and not pending and sim.agent_count() == 0:
            break
    bar.close()
    tracks, dropped = _to_tracks(samples, sample_period)
    report = SimulationReport(len(born), len(born) - sim.agent_count() - stuck, stuck, retries, dropped)
    return tracks, report


def _add_person(sim, jps, rng, plan, kind, origin, exits, waypoints, exit_weights, browse_weights, demand):
    """Add one person with a fresh journey; None if the spawn point is taken."""
    weights = {k: w for k, w in exit_weights.items() if k != origin and k != f"shop:{origin}" and w > 0}
    destination = _choose(rng, weights)
    stages = []
    if rng.random() < demand.browse_probability:
        for _ in range(rng.integers(1, demand.max_browse + 1)):
            stages.append(waypoints[_choose(rng, browse_weights)])
    if rng.random() < demand.wander_probability:
        for _ in range(rng.integers(1, 3)):
            stages.insert(rng.integers(0, len(stages) + 1), sim.add_waypoint_stage(_random_point(rng, plan), 1.0))
    stages.append(exits[destination])
    journey = jps.JourneyDescription(stages)
    for a, b in itertools.pairwise(stages):
        journey.set_transition_for_stage(a, jps.Transition.create_fixed_transition(b))
    position = _spawn_point(rng, plan, kind, origin)
    if not plan.walkable.contains(Point(position).buffer(0.25)):
        return None
    speed = float(np.clip(rng.normal(SPEED_MEAN, SPEED_SD), *SPEED_RANGE))
    params = jps.CollisionFreeSpeedModelAgentParameters(
        journey_id=sim.add_journey(journey),
        stage_id=stages[0],
        position=position,
        desired_speed=speed,
        radius=float(rng.uniform(0.18, 0.25)),
    )
    try:
        return sim.add_agent(params)
    except RuntimeError:
        return None


def _random_point(rng, plan: FloorPlan, clearance: float = 0.6) -> tuple[float, float]:
    """A uniform point of the walkable area at least `clearance` from any obstacle."""
    x0, y0, x1, y1 = plan.walkable.bounds
    while True:
        p = (float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1)))
        if plan.walkable.contains(Point(p).buffer(clearance)):
            return p


def _to_tracks(samples: dict, sample_period: float) -> tuple[Tracks, int]:
    cols = {k: np.asarray(v, float) for k, v in samples.items()}
    # JuPedSim numbers agents across all simulations of a process: renumber from 1 by first appearance.
    _, first, inverse = np.unique(cols["person_id"].astype(np.int64), return_index=True, return_inverse=True)
    rank = np.empty_like(first)
    rank[np.argsort(first)] = np.arange(first.size)
    pid = rank[inverse].astype(np.int64) + 1
    angle = motion_angles_from_positions(pid, cols["time"], cols["x"], cols["y"])
    speed = speeds_from_positions(pid, cols["time"], cols["x"], cols["y"])
    keep = np.isfinite(angle)
    tracks = Tracks(
        time=cols["time"][keep],
        person_id=pid[keep],
        x=cols["x"][keep],
        y=cols["y"][keep],
        velocity=speed[keep],
        motion_angle=angle[keep],
        n_dropped=int((~keep).sum()),
    )
    return tracks, int((~keep).sum())
