"""Whether a scenario of a route file can be placed: its own run-time set-up (the ego's start
pose where it sets one, then `setup`: its lanes, junction movements, parking spot, the room
for its actors), run on an empty world of the route's map. The route generator asks before it
places a scenario, so that what it writes does not get left out at run time; the runner still
records any scenario that cannot be placed (traffic may block a spawn)."""

from __future__ import annotations

import math

from scenarios.registry import make_scenario
from scenarios.route_file import ScenarioSpec
from sim.config import WorldConfig
from sim.route import Route
from sim.world import World


def empty_world(map_name: str, map_seed: int) -> World:
    """A world of the map with no background traffic or walkers, for placement checks."""
    return World(WorldConfig(map=map_name, map_seed=int(map_seed), vehicles_count=0,
                             pedestrians_count=0))


def placement_error(world: World, dense: Route, spec: ScenarioSpec) -> str | None:
    """Why `spec` cannot be placed on the dense route `dense` of `world`'s map (its set-up's
    ValueError), None when it can. Resets `world`."""
    x, y, _z, yaw_deg = spec.trigger_point
    try:
        sc = make_scenario(spec.type, spec.name, (x, y, math.radians(yaw_deg)),
                           {k: v.plain() for k, v in spec.params.items()})
        pose = sc.start_pose(world, dense)
        xy, heading = pose if pose is not None else (dense.points[0], float(dense.heading[0]))
        world.reset(0, xy, heading, 0.0)
        sc.setup(world, dense)
    except ValueError as e:
        return str(e)
    return None


__all__ = ["empty_world", "placement_error"]
