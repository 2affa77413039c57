"""A driver's navigation inputs on its route, computed once for the expert (its CoT labels)
and the agent's closed-loop driver (its model inputs), so that the two cannot drift apart:
the ego's lane (the route's lane where the ego is on none), that lane's speed limit, whether
the ego is inside a junction, the distance to the next junction entry and the command there,
and the target point, with a near route point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from expert.config import ExpertConfig
from expert.route_view import RouteView, next_junction, route_points
from sim.types import RoadOption


@dataclass(frozen=True)
class Navigation:
    """lane: lane id; speed_limit_kmh: its limit (km/h, as the CoT labels it); junction: the
    ego is inside one; junction_distance_m: from the ego's front to the next junction entry
    (0 inside one, inf beyond the command lookahead); command: the RoadOption there (else the
    current one); target_point: (2,) m in the ego frame, `target_point_m` along the route;
    near_point: (2,) m in the ego frame, `near_point_m` along it."""

    lane: int
    speed_limit_kmh: float
    junction: bool
    junction_distance_m: float
    command: RoadOption
    target_point: np.ndarray
    near_point: np.ndarray


def current_lane(world, view: RouteView) -> int:
    """The ego's lane, or the route's lane at the ego's progress when it is on none."""
    return world.ego_lane if world.ego_lane >= 0 else int(view.route.lanes[view.i])


def navigation(world, view: RouteView, in_junction: np.ndarray, cfg: ExpertConfig,
               half_len_m: float) -> Navigation:
    """The navigation inputs (`Navigation`) of the world's ego on `view` (updated to the ego
    already); in_junction (M,) bool per route point; half_len_m: half the ego's length (m)."""
    e, lanes = world.ego, world.map.lanes
    lane = current_lane(world, view)
    inside = bool(world.ego_lane >= 0 and lanes.junction[world.ego_lane] >= 0)
    junction_m, command = next_junction(view, in_junction, cfg.command_lookahead_m,
                                        half_len_m, inside)
    far, near = route_points(view, e.xy, e.heading, (cfg.target_point_m, cfg.near_point_m))
    return Navigation(lane, float(lanes.speed_limit[lane]) * 3.6, inside, junction_m, command,
                      far, near)


__all__ = ["Navigation", "current_lane", "navigation"]
