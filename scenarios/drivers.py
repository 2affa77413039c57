"""Baseline drivers for closed-loop evaluation (they need the world only, like the expert).

`IDMDriver` ("idm"): the naive lane-following baseline. Steering is sim.follower.RouteFollower's
pure pursuit on the route; speed is the Intelligent Driver Model (Treiber et al. 2000)

    a = a_max (1 - (v / v0)^4 - (s* / s)^2),   s* = s0 + v T + v (v - v_lead) / (2 sqrt(a_max b))

against the nearest vehicle or bicycle whose centre lies on the route corridor ahead (within
`look_m` m along the route and `corridor_m` + half its width of the route line; its speed taken
along the route), the gap s being the route arc between the two minus half of both lengths.
The desired speed v0 is the lane's speed limit (`off_lane_mps` off the lanes), capped before
bends so that comfortable braking (`comfort_decel_mps2`) reaches sqrt(a_lat / curvature) at
each route point ahead. The acceleration becomes throttle or brake through the ego's own
mapping (sim.ego.longitudinal_accel). It does NOT stop for red lights or stop signs and does
NOT see pedestrians or props: it is the floor the other drivers are measured against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.ego import longitudinal_accel
from sim.follower import RouteFollower
from sim.map import Map
from sim.route import Route
from sim.types import ActorKind

FOLLOWED_KINDS = (int(ActorKind.VEHICLE), int(ActorKind.BICYCLE))


@dataclass(frozen=True)
class IDMConfig:
    """IDM constants (sim.traffic's defaults; SI units) and the path search."""

    accel_mps2: float = 1.6  # a_max
    comfort_decel_mps2: float = 2.5  # b
    headway_s: float = 1.2  # T
    min_gap_m: float = 2.0  # s0
    lateral_accel_mps2: float = 2.5  # bend speed: v = sqrt(a_lat / curvature)
    look_m: int = 60  # route points (1 m apart) searched for a leader and for bends
    corridor_m: float = 1.2  # leader: centre within this + its half width of the route line
    curvature_span_m: int = 5  # heading change measured over this many route points
    off_lane_mps: float = 8.0


def idm_accel(cfg: IDMConfig, v: float, v0: float, gap_m: float, v_lead: float) -> float:
    """IDM acceleration (m/s^2) at speed v (m/s) towards desired speed v0, with a leader at
    `gap_m` m moving at `v_lead` m/s (gap inf: free road)."""
    free = 1.0 - (v / max(v0, 0.1)) ** 4
    if not math.isfinite(gap_m):
        return cfg.accel_mps2 * free
    s_star = cfg.min_gap_m + max(0.0, v * cfg.headway_s + v * (v - v_lead)
                                 / (2.0 * math.sqrt(cfg.accel_mps2 * cfg.comfort_decel_mps2)))
    return cfg.accel_mps2 * (free - (s_star / max(gap_m, 0.05)) ** 2)


class IDMDriver:
    """The naive baseline (module docstring): pure pursuit + IDM, no lights, signs or walkers."""

    name = "idm"

    def __init__(self, config: IDMConfig = IDMConfig()) -> None:
        self.cfg = config
        self.follower: RouteFollower | None = None
        self.route: Route | None = None
        self.curve_mps = np.zeros(0)

    def reset(self, world_map: Map, route: Route) -> None:
        self.route, self.follower = route, RouteFollower(route)
        k = self.cfg.curvature_span_m
        head = np.unwrap(route.heading)
        kappa = np.zeros(len(route))
        if len(route) > k:
            kappa[:-k] = np.abs(head[k:] - head[:-k]) / k  # rad per m
        with np.errstate(divide="ignore"):
            self.curve_mps = np.sqrt(self.cfg.lateral_accel_mps2 / kappa)

    def leader(self, world, i: int, ego_half_m: float) -> tuple[float, float]:
        """(gap m, speed along the route m/s) of the nearest vehicle or bicycle on the route
        corridor ahead of route point `i`; (inf, 0) when there is none."""
        t = world.actors()
        pts = self.route.points[i: i + self.cfg.look_m]
        keep = np.isin(t.kind, FOLLOWED_KINDS) & (t.id != 0)
        keep &= np.hypot(*(t.xy - world.ego.xy).T) < self.cfg.look_m + 10.0
        rows = np.flatnonzero(keep)
        if len(rows) == 0 or len(pts) == 0:
            return math.inf, 0.0
        d = np.linalg.norm(t.xy[rows, None, :] - pts[None], axis=2)  # (K, L)
        j = np.argmin(d, axis=1)
        on = d[np.arange(len(rows)), j] < self.cfg.corridor_m + t.width[rows] / 2
        if not on.any():
            return math.inf, 0.0
        rows, j = rows[on], j[on]
        gap = j - t.length[rows] / 2 - ego_half_m
        k = int(np.argmin(gap))
        h = self.route.heading[i + j[k]]
        along = float(t.speed[rows[k]] * math.cos(float(t.heading[rows[k]]) - float(h)))
        return float(gap[k]), max(along, 0.0)

    def step(self, world) -> tuple[float, float, float]:
        if self.follower is None:
            raise RuntimeError("IDMDriver.step before reset")
        e, lane, cfg = world.ego, world.ego_lane, self.cfg
        limit = float(world.map.lanes.speed_limit[lane]) if lane >= 0 else cfg.off_lane_mps
        _, steer, _ = self.follower.control(e.xy, e.heading, e.speed, limit, np.zeros((0, 2)))
        i = self.follower.i
        ahead = self.curve_mps[i: i + cfg.look_m]
        dist = np.arange(len(ahead), dtype=float)
        v0 = min(limit, float(np.min(np.sqrt(ahead ** 2 + 2 * cfg.comfort_decel_mps2 * dist))))
        gap, v_lead = self.leader(world, i, world.config.ego.length_m / 2)
        a = idm_accel(cfg, e.speed, v0, gap, v_lead)
        ego = world.config.ego
        idle = longitudinal_accel(ego, e.speed, 0.0, 0.0)  # rolling resistance and drag
        if a >= idle:
            full = longitudinal_accel(ego, e.speed, 1.0, 0.0) - idle
            return min((a - idle) / max(full, 1e-6), 1.0), steer, 0.0
        return 0.0, steer, min((idle - a) / ego.brake_max_mps2, 1.0)


__all__ = ["IDMConfig", "IDMDriver", "idm_accel"]
