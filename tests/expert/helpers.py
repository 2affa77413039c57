"""Scene helpers for the expert tests: small worlds, routes through chosen lanes, a drive loop
that records what the expert thought and did every step."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from expert.cot import CoT
from expert.policy import Expert
from sim.collisions import CollisionEvent
from sim.config import WorldConfig
from sim.map import Map
from sim.route import Route, plan_route
from sim.types import RoadOption
from sim.world import World


def small_world(map_name: str = "urban", vehicles: int = 0, pedestrians: int = 0,
                radius_m: float = 160.0) -> World:
    """A world with few (default: no) background actors; reset it before use."""
    return World(WorldConfig(map=map_name, vehicles_count=vehicles,
                             pedestrians_count=pedestrians, traffic_radius_m=radius_m))


def lane_pose(m: Map, lane: int, s: float) -> tuple[np.ndarray, float]:
    """World point (2,) and heading (rad) at arc length `s` m on `lane`."""
    xy, h = m.lanes.pose(np.array([lane]), np.array([s]))
    return xy[0], float(h[0])


def route_through(m: Map, entry: int, turn: RoadOption, before_m: float, after_m: float = 30.0
                  ) -> tuple[Route, int]:
    """A route starting `before_m` m before the end of `entry`, through its connector with the
    given turn, ending `after_m` m into the exit lane. Returns (route, connector)."""
    lt = m.lanes
    conn = next(int(c) for c in lt.successors[entry] if c >= 0 and lt.turn[c] == turn)
    exit_lane = int(lt.successors[conn, 0])
    start, h = lane_pose(m, entry, max(float(lt.length[entry]) - before_m, 0.5))
    goal, _ = lane_pose(m, exit_lane, min(after_m, float(lt.length[exit_lane]) - 1.0))
    return plan_route(m, start, goal, h), conn


@dataclass
class Trace:
    """Per-step record of a drive (lists of equal length, one entry per expert step)."""

    cots: list[CoT] = field(default_factory=list)
    speed: list[float] = field(default_factory=list)  # ego speed after the step, m/s
    lane: list[int] = field(default_factory=list)  # ego lane after the step
    xy: list[np.ndarray] = field(default_factory=list)
    heading: list[float] = field(default_factory=list)
    events: list[CollisionEvent] = field(default_factory=list)

    def ego_events(self) -> list[CollisionEvent]:
        return [e for e in self.events if 0 in (e.id_a, e.id_b)]


def drive(world: World, expert: Expert, steps: int, trace: Trace | None = None,
          until_route_end: bool = True, on_step=None) -> Trace:
    """Let the expert drive `steps` 20 Hz steps (stopping at the route's end unless told not
    to); `on_step(k, world, cot)` runs before each world step."""
    trace = trace or Trace()
    route = expert.view.route
    for k in range(steps):
        control, cot = expert.step(world)
        if on_step is not None:
            on_step(k, world, cot)
        trace.events.extend(world.step(*control))
        trace.cots.append(cot)
        trace.speed.append(world.ego.speed)
        trace.lane.append(world.ego_lane)
        trace.xy.append(world.ego.xy.copy())
        trace.heading.append(world.ego.heading)
        if until_route_end and expert.view.i >= len(route) - 3:
            break
    return trace


def switches(seq: list) -> int:
    """How many times consecutive entries differ."""
    return sum(a != b for a, b in itertools.pairwise(seq))
