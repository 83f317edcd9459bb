"""Crowds walking through a floor plan, simulated with JuPedSim's collision-free speed model."""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any

import numpy as np
from shapely.geometry import Point
from tqdm.auto import tqdm

from bff_jax.errors import InputError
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
      max_wander: at most this many random points (uniform 1..max_wander).
      stand_probability: chance, at each place stopped by, of standing there
        for a time drawn uniformly from `stand_s` seconds.
      queue_probability: chance that a person arriving at an entrance first
        lines up in one of the plan's queues (unless it is full), whose
        heads are served one every `service_s` seconds. A group joins when
        the queue has room for one; members beyond its positions wait at
        its back.
      group_probability: chance that an arrival is a group of 2 to
        `max_group` people who share one journey and the slowest speed.
      speed_mean, speed_sd: desired speeds, normal, clipped to `SPEED_RANGE`.
      time_gap: range of the model's time gap per person (s; how closely
        one follows the person ahead); None keeps JuPedSim's 1 s.
      phases: the period cut into this many equal parts (times of day); in
        part j each entrance's arrival rate and exit weight are multiplied by
        phases[j].get(entrance, 1), the shops' by phases[j].get("shops", 1).
        Empty: the same demand throughout.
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
    max_wander: int = 2
    stand_probability: float = 0.0
    stand_s: tuple[float, float] = (3.0, 30.0)
    queue_probability: float = 0.0
    service_s: float = 8.0
    group_probability: float = 0.0
    max_group: int = 3
    speed_mean: float = SPEED_MEAN
    speed_sd: float = SPEED_SD
    time_gap: tuple[float, float] | None = None
    phases: tuple[dict[str, float], ...] = ()

    def __post_init__(self):
        if not self.duration_s > 0:
            raise InputError(f"Demand: duration_s must be positive, got {self.duration_s}")
        for name in (
            "browse_probability",
            "wander_probability",
            "stand_probability",
            "queue_probability",
            "group_probability",
        ):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise InputError(f"Demand: {name} must lie in [0, 1], got {getattr(self, name)}")
        for name in ("max_browse", "max_wander"):
            if getattr(self, name) < 1:
                raise InputError(f"Demand: {name} must be at least 1, got {getattr(self, name)}")
        if self.max_group < 2:
            raise InputError(f"Demand: max_group must be at least 2 (a group), got {self.max_group}")
        for name in ("stand_s", "time_gap"):
            lo_hi = getattr(self, name)
            if lo_hi is not None and not 0 <= lo_hi[0] <= lo_hi[1]:
                raise InputError(f"Demand: {name} must be a range (low, high) with 0 <= low <= high, got {lo_hi}")
        if not (self.service_s > 0 and self.speed_mean > 0 and self.speed_sd >= 0):
            raise InputError("Demand: service_s and speed_mean must be positive and speed_sd non-negative")
        if any(f < 0 for phase in self.phases for f in phase.values()):
            raise InputError("Demand: phase factors must be non-negative")

    def phase_at(self, t: float) -> int:
        """The part of the period time t falls in (0 without phases)."""
        if not self.phases:
            return 0
        return min(int(t / self.duration_s * len(self.phases)), len(self.phases) - 1)

    def factor(self, phase: int, place: str) -> float:
        """The multiplier of an entrance's (or, for "shops", the shops') rate and weight in a phase."""
        return self.phases[phase].get(place, 1.0) if self.phases else 1.0


@dataclasses.dataclass(frozen=True)
class SimulationReport:
    """Counts of one simulation; `group_members_not_placed` are group members whose spawn point was taken."""

    people: int
    finished: int
    removed_stuck: int
    spawn_retries: int
    dropped_stationary: int
    groups: int = 0
    group_members_not_placed: int = 0
    stood: int = 0
    queued: int = 0


def _choose(rng, weights: dict[str, float]):
    names = sorted(weights)
    p = np.array([weights[n] for n in names], float)
    return names[rng.choice(len(names), p=p / p.sum())]


def _arrivals(rng, plan: FloorPlan, demand: Demand) -> list[tuple[float, str, str]]:
    """(time, kind, origin) of every arrival, sorted by time."""
    events = []
    places = set(plan.entrances) | {"shops"}
    unknown = sorted({k for phase in demand.phases for k in phase} - places)
    if unknown:
        raise InputError(f"demand: phases name {unknown}, which are neither entrances of plan {plan.name} nor 'shops'")
    parts = max(1, len(demand.phases))
    length = demand.duration_s / parts
    for name, rate in demand.entrance_rates.items():
        if name not in plan.entrances:
            raise InputError(f"demand: unknown entrance {name!r} for plan {plan.name}")
        for j in range(parts):
            n = rng.poisson(rate * demand.factor(j, name) * length)
            events += [(t, "entrance", name) for t in rng.uniform(j * length, (j + 1) * length, n)]
    shops = sorted(plan.shops)
    if not shops:
        if demand.shop_rate > 0:
            raise InputError(f"demand: shop_rate {demand.shop_rate} but plan {plan.name} has no shops")
        return sorted(events)
    for j in range(parts):
        n = rng.poisson(demand.shop_rate * demand.factor(j, "shops") * length)
        times = rng.uniform(j * length, (j + 1) * length, n)
        events += [(t, "shop", shops[i]) for t, i in zip(times, rng.integers(0, len(shops), n))]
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

    world = _world(jps, plan, demand, seed, dt)
    sim = world.sim
    arrivals = _arrivals(world.rng, plan, demand)
    pending: list[tuple[float, str, str]] = []
    born: dict[int, float] = {}
    samples: dict[str, list[float]] = {"time": [], "person_id": [], "x": [], "y": []}
    every = max(1, round(sample_period / dt))
    service_every = max(1, round(demand.service_s / dt))
    stands = _Stands()
    counts = {"groups": 0, "group_members_not_placed": 0, "queued": 0, "retries": 0}
    stuck = next_arrival = 0
    steps = int(np.ceil((demand.duration_s + max_age_s) / dt))
    bar = tqdm(range(steps), desc=f"simulating {plan.name}", unit="step", disable=not progress, mininterval=1.0)
    for step in bar:
        now = step * dt
        while next_arrival < len(arrivals) and arrivals[next_arrival][0] <= now:
            pending.append(arrivals[next_arrival])
            next_arrival += 1
        pending = _admit(world, pending, now, born, stands, counts)
        if world.queues and step % service_every == 0:
            for stage in world.queues.values():
                queue = sim.get_stage(stage)
                if queue.count_enqueued() > 0:
                    queue.pop(1)
        if stands.active and step % every == 0:
            stands.update(sim, now)
        if step % every == 0:
            stuck += _sample(sim, now, born, samples, max_age_s)
            bar.set_postfix(people=len(born), walking=sim.agent_count(), refresh=False)
        sim.iterate()
        if next_arrival == len(arrivals) and not pending and sim.agent_count() == 0:
            break
    bar.close()
    tracks, dropped = _to_tracks(samples, sample_period)
    finished, retries = len(born) - sim.agent_count() - stuck, counts.pop("retries")
    return tracks, SimulationReport(len(born), finished, stuck, retries, dropped, stood=stands.stood, **counts)


@dataclasses.dataclass
class _World:
    """A simulation and what placing people in it needs: its stages, the demand's weights, the random stream."""

    sim: Any
    jps: Any
    rng: np.random.Generator
    plan: FloorPlan
    demand: Demand
    exits: dict
    waypoints: dict
    exit_weights: dict
    browse_weights: dict
    queues: dict


def _world(jps, plan: FloorPlan, demand: Demand, seed: int, dt: float) -> _World:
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
    queues = {name: sim.add_queue_stage(list(positions)) for name, positions in sorted(plan.queues.items())}
    return _World(sim, jps, rng, plan, demand, exits, waypoints, exit_weights, browse_weights, queues)


def _admit(world: _World, pending: list, now: float, born: dict, stands, counts: dict) -> list:
    """Add the people whose arrival is due; returns those whose spawn point was taken (tried again next step)."""
    still_pending = []
    for event in pending:
        _, kind, origin = event
        group = _add_person(world, kind, origin)
        if group is None:
            still_pending.append(event)
            counts["retries"] += 1
            continue
        for agent in group.agents:
            born[agent] = now
            stands.add(agent, group.stands)
        counts["groups"] += len(group.agents) > 1 or group.missing > 0
        counts["group_members_not_placed"] += group.missing
        counts["queued"] += len(group.agents) if group.queued else 0
    return still_pending


def _sample(sim, now: float, born: dict, samples: dict, max_age_s: float) -> int:
    """Record everybody's position; remove (and return how many) have walked longer than `max_age_s`."""
    stuck = 0
    for agent in sim.agents():
        x, y = agent.position
        samples["time"].append(now)
        samples["person_id"].append(agent.id)
        samples["x"].append(x)
        samples["y"].append(y)
        if now - born[agent.id] > max_age_s:
            sim.mark_agent_for_removal(agent.id)
            stuck += 1
    return stuck


@dataclasses.dataclass
class _Group:
    agents: list[int]
    stands: list[tuple[int, float]]
    queued: bool
    missing: int


class _Stands:
    """People who stand still for a while when they reach given waypoints.

    Each person has an ordered list of (waypoint stage, seconds). Once the
    person's current stage has been the head waypoint and then moves on,
    the desired speed is set to 0 for that long, then restored.
    """

    def __init__(self):
        self.todo: dict[int, list[list]] = {}
        self.resume: dict[int, tuple[float, float]] = {}
        self.stood = 0

    @property
    def active(self) -> bool:
        return bool(self.todo or self.resume)

    def add(self, agent: int, stands: list[tuple[int, float]]) -> None:
        if stands:
            self.todo[agent] = [[stage, seconds, False] for stage, seconds in stands]

    def update(self, sim, now: float) -> None:
        alive = {a.id: a for a in sim.agents()}
        for agent, (at, speed) in list(self.resume.items()):
            if agent not in alive:
                del self.resume[agent]
            elif now >= at:
                alive[agent].model.desired_speed = speed
                del self.resume[agent]
        for agent, todo in list(self.todo.items()):
            person = alive.get(agent)
            if person is None:
                del self.todo[agent]
                continue
            head = todo[0]
            if person.stage_id == head[0]:
                head[2] = True
            elif head[2] and agent not in self.resume:
                self.resume[agent] = (now + head[1], person.model.desired_speed)
                person.model.desired_speed = 0.0
                self.stood += 1
                todo.pop(0)
                if not todo:
                    del self.todo[agent]


def _add_person(world: _World, kind: str, origin: str):
    """Add one person, or a group, with a fresh journey; None if the spawn point is taken."""
    stages, stands, queued = _journey(world, kind, origin)
    sim, jps, rng, plan, demand = world.sim, world.jps, world.rng, world.plan, world.demand
    size = 1
    if demand.group_probability > 0 and rng.random() < demand.group_probability:
        size = int(rng.integers(2, demand.max_group + 1))
    position = _spawn_point(rng, plan, kind, origin)
    if not plan.walkable.contains(Point(position).buffer(0.25)):
        return None
    journey = jps.JourneyDescription(stages)
    for a, b in itertools.pairwise(stages):
        journey.set_transition_for_stage(a, jps.Transition.create_fixed_transition(b))
    journey_id = sim.add_journey(journey)
    speed = float(np.clip(rng.normal(demand.speed_mean, demand.speed_sd), *SPEED_RANGE))
    if size > 1:
        speed = min(
            speed,
            *(float(np.clip(rng.normal(demand.speed_mean, demand.speed_sd), *SPEED_RANGE)) for _ in range(size - 1)),
        )
    agents: list[int] = []
    for member in range(size):
        at = position
        if member:
            at = _beside(rng, plan, position, agents and [sim.agent(a).position for a in agents])
            if at is None:
                continue
        params = jps.CollisionFreeSpeedModelAgentParameters(
            journey_id=journey_id,
            stage_id=stages[0],
            position=at,
            desired_speed=speed,
            radius=float(rng.uniform(0.18, 0.25)),
        )
        if demand.time_gap is not None:
            params.time_gap = float(rng.uniform(*demand.time_gap))
        try:
            agents.append(sim.add_agent(params))
        except RuntimeError:
            if not member:
                return None
    if not agents:
        return None
    return _Group(agents, stands, queued, size - len(agents))


def _journey(world: _World, kind: str, origin: str) -> tuple[list, list, bool]:
    """(stages, stands, queued) of a new person's journey: browsing and wandering waypoints, perhaps a queue
    first, then an exit other than the one they came in by."""
    sim, rng, plan, demand, queues = world.sim, world.rng, world.plan, world.demand, world.queues
    phase = demand.phase_at(sim.elapsed_time())
    weights = {
        k: w * demand.factor(phase, "shops" if k.startswith("shop:") else k)
        for k, w in world.exit_weights.items()
        if k != origin and k != f"shop:{origin}"
    }
    weights = {k: w for k, w in weights.items() if w > 0}
    destination = _choose(rng, weights)
    stages = []
    stands = []
    if world.waypoints and rng.random() < demand.browse_probability:
        for _ in range(rng.integers(1, demand.max_browse + 1)):
            stages.append(world.waypoints[_choose(rng, world.browse_weights)])
            if demand.stand_probability > 0 and rng.random() < demand.stand_probability:
                stands.append((stages[-1], float(rng.uniform(*demand.stand_s))))
    if rng.random() < demand.wander_probability:
        for _ in range(rng.integers(1, demand.max_wander + 1)):
            stages.insert(rng.integers(0, len(stages) + 1), sim.add_waypoint_stage(_random_point(rng, plan), 1.0))
    queued = bool(queues) and kind == "entrance" and demand.queue_probability > 0
    queued = queued and rng.random() < demand.queue_probability
    if queued:
        name = sorted(queues)[rng.integers(0, len(queues))]
        queue = sim.get_stage(queues[name])
        queued = queue.count_enqueued() + queue.count_targeting() < len(plan.queues[name])  # a full queue: walk on
        if queued:
            stages.insert(0, queues[name])
    stages.append(world.exits[destination])
    return stages, stands, queued


def _beside(rng, plan: FloorPlan, position, taken, tries: int = 6):
    """A free point within 1 m of `position`, 0.5 m from the group members already `taken`; None if none found."""
    for _ in range(tries):
        at = (position[0] + rng.uniform(-1.0, 1.0), position[1] + rng.uniform(-1.0, 1.0))
        clear = all(np.hypot(at[0] - p[0], at[1] - p[1]) >= 0.55 for p in taken or ())
        if clear and plan.walkable.contains(Point(at).buffer(0.25)):
            return at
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
