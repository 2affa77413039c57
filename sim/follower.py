"""A plain route follower for the ego: pure pursuit on the route for steering, a proportional
speed controller towards a cruise speed capped by the lane's limit, braking for the nearest
actor ahead on the route corridor. It obeys no signals: it exists to drive the world in
benchmarks and tests, not to be a good driver (that is the expert's job).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.route import Route


@dataclass(frozen=True)
class FollowerConfig:
    cruise_mps: float = 10.0
    lookahead_min_m: float = 4.0
    lookahead_s: float = 0.8  # lookahead grows with speed: min + speed * this
    speed_gain: float = 0.5  # throttle or brake per m/s of speed error
    keep_gap_m: float = 8.0  # brake when an actor is closer than this on the corridor


class RouteFollower:
    """Drives a `Route`. Call `control(world)` each step; returns (throttle, steer, brake)."""

    def __init__(self, route: Route, config: FollowerConfig = FollowerConfig(),
                 max_steer_rad: float = 0.6, wheelbase_m: float = 2.9):
        self.route = route
        self.cfg = config
        self.max_steer = max_steer_rad
        self.wheelbase = wheelbase_m
        self.i = 0  # index of the nearest route point so far

    def progress_m(self) -> float:
        """Distance driven along the route (m), from the nearest point reached."""
        return float(self.i)

    def drive(self, world) -> tuple[float, float, float]:
        """Control for the world's ego: the lane's limit (8 m/s off lanes), keeping clear of
        the traffic."""
        e, lane = world.ego, world.ego_lane
        limit = float(world.map.lanes.speed_limit[lane]) if lane >= 0 else 8.0
        return self.control(e.xy, e.heading, e.speed, limit, world.traffic.xy)

    def control(self, ego_xy: np.ndarray, ego_heading: float, ego_speed: float,
                speed_limit_mps: float, others_xy: np.ndarray) -> tuple[float, float, float]:
        """others_xy (N, 2): actors to keep clear of (m)."""
        pts = self.route.points
        lo, hi = self.i, min(self.i + 30, len(pts))
        d = np.sum((pts[lo:hi] - ego_xy) ** 2, axis=1)
        self.i = lo + int(np.argmin(d))
        look = self.cfg.lookahead_min_m + ego_speed * self.cfg.lookahead_s
        j = min(self.i + round(look), len(pts) - 1)
        dx, dy = pts[j] - ego_xy
        c, s = math.cos(ego_heading), math.sin(ego_heading)
        lx, ly = dx * c + dy * s, -dx * s + dy * c
        curvature = 2.0 * ly / max(lx * lx + ly * ly, 1e-6)
        steer = math.atan(curvature * self.wheelbase) / self.max_steer
        target = min(self.cfg.cruise_mps, speed_limit_mps)
        if self.i >= len(pts) - 2:
            target = 0.0
        if len(others_xy):
            rel = others_xy - ego_xy
            ahead = rel[:, 0] * c + rel[:, 1] * s
            side = -rel[:, 0] * s + rel[:, 1] * c
            block = (ahead > 0) & (ahead < self.cfg.keep_gap_m + 2.5 + ego_speed) & (
                np.abs(side) < 1.8)
            if block.any():
                target = 0.0
        err = target - ego_speed
        throttle = min(max(self.cfg.speed_gain * err, 0.0), 1.0)
        brake = min(max(-self.cfg.speed_gain * err, 0.0), 1.0) if err < -0.2 or target == 0 else 0.0
        return throttle, max(-1.0, min(1.0, steer)), brake
