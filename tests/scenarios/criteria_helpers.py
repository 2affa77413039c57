"""Stand-ins for the criteria / runner tests: quiet worlds, route pieces, simple drivers and
scenarios (no dependency on scenarios.route_file or scenarios.registry)."""

from __future__ import annotations

import numpy as np

from sim.config import WorldConfig
from sim.follower import RouteFollower
from sim.map import Map
from sim.route import Route, random_route
from sim.types import ActorKind, LightState
from sim.world import World, get_map


def config(map_name: str = "urban", vehicles: int = 0, pedestrians: int = 0) -> WorldConfig:
    return WorldConfig(map=map_name, vehicles_count=vehicles, pedestrians_count=pedestrians)


def sub_route(route: Route, lo: int, hi: int) -> Route:
    """Points lo:hi of a route."""
    return Route(*(np.asarray(getattr(route, f))[lo:hi]
                   for f in ("points", "options", "lanes", "s", "heading")))


def route_through(world_map: Map, field: str, before_m: int = 60, after_m: int = 30,
                  max_seeds: int = 200) -> Route:
    """A piece of a random route that drives a lane controlled by a light (field "light") or a
    stop sign ("stop_sign"): `before_m` m before that lane's end to `after_m` m after it."""
    col = getattr(world_map.lanes, field)
    for seed in range(max_seeds):
        r = random_route(world_map, np.random.default_rng(seed), 150.0)
        hits = np.flatnonzero(col[r.lanes] >= 0)
        if len(hits) == 0:
            continue
        gaps = np.flatnonzero(np.diff(hits) > 1)
        last = int(hits[gaps[0]] if len(gaps) else hits[-1])  # end of the first run of hits
        lo, hi = last - before_m, last + after_m
        if lo >= 0 and hi <= len(r):
            return sub_route(r, lo, hi)
    raise AssertionError(f"no route through a {field} lane")


def short_route(map_name: str = "urban", seed: int = 1, length_m: float = 120.0) -> Route:
    return random_route(get_map(config(map_name)), np.random.default_rng(seed), length_m)


class StillDriver:
    """Never moves: full brake."""

    name = "still"

    def reset(self, world_map: Map, route: Route) -> None:
        pass

    def step(self, world) -> tuple[float, float, float]:
        return 0.0, 0.0, 1.0


class RamDriver:
    """Follows the route at `cruise_mps` seeing no other actor (drives into whatever is ahead)."""

    name = "ram"

    def __init__(self, cruise_mps: float = 8.0) -> None:
        self.cruise = cruise_mps

    def reset(self, world_map: Map, route: Route) -> None:
        self.f = RouteFollower(route)

    def step(self, world) -> tuple[float, float, float]:
        e = world.ego
        return self.f.control(e.xy, e.heading, e.speed, self.cruise, np.zeros((0, 2)))


class StraightDriver:
    """Drives straight ahead with a fixed throttle, whatever the route does."""

    name = "straight"

    def reset(self, world_map: Map, route: Route) -> None:
        pass

    def step(self, world) -> tuple[float, float, float]:
        return (0.6 if world.ego.speed < 10.0 else 0.0), 0.0, 0.0


class ParkedCarAhead:
    """Scenario stand-in: a vehicle standing on the route `ahead_m` m from its start."""

    def __init__(self, ahead_m: int = 25) -> None:
        self.ahead = ahead_m
        self.timed_out = False

    def setup(self, world, route: Route) -> None:
        p = route.points[self.ahead]
        self.id = world.script_crossing(ActorKind.VEHICLE, p, p, 0.0)

    def tick(self, world) -> None:
        pass


class AllRed:
    """Scenario stand-in: every traffic light of the map forced red."""

    timed_out = False

    def setup(self, world, route: Route) -> None:
        world.signals.force(np.arange(len(world.map.lights)), LightState.RED)

    def tick(self, world) -> None:
        pass


class TimesOut:
    """Scenario stand-in that reports a timeout from `after_s` s on."""

    name = "TimesOut"

    def __init__(self, after_s: float = 1.0) -> None:
        self.after = after_s
        self.timed_out = False

    def setup(self, world, route: Route) -> None:
        pass

    def tick(self, world) -> None:
        self.timed_out = world.t >= self.after


def make_world(cfg: WorldConfig) -> World:
    return World(cfg)
