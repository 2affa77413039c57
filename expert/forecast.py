"""Collision forecast: other actors rolled forward with a kinematic bicycle holding their current
action (acceleration and steering, i.e. curvature), the map's static props (parked cars,
buildings, poles, trees) held where they stand, the ego rolled forward by its PID controllers
following the planned waypoints; boxes tested for overlap at every future frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from expert.config import ExpertConfig
from expert.formulas import first_waypoint_distance_m
from expert.pid import PID
from expert.route_view import RouteView
from sim.ego import EgoConfig, EgoState, bicycle_step
from sim.geometry import boxes_overlap
from sim.map import PropKind, Props

MAX_CURVATURE = 0.3  # 1/m: no actor is forecast to turn tighter than this
BRAKE_PER_U = 5.0  # longitudinal PID output per unit of brake


@dataclass(frozen=True)
class Forecast:
    """Predicted collisions: per actor (A,), the first colliding frame (-1: none)."""

    first_hit: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        return self.first_hit >= 0


@dataclass(frozen=True)
class StaticObstacles:
    """The map's static props as collision boxes. R props: centre `xy` (R, 2) m, `yaw` (R,) rad,
    `length` / `width` (R,) m (a tree or pole: the square around its trunk circle), `radius`
    (R,) m of the bounding circle and `parked` (R,) bool (parked cars, which the CoT reports as
    vehicles)."""

    xy: np.ndarray
    yaw: np.ndarray
    length: np.ndarray
    width: np.ndarray
    radius: np.ndarray
    parked: np.ndarray

    @staticmethod
    def of_props(props: Props) -> StaticObstacles:
        size = np.asarray(props.size, float).reshape(-1, 3)
        round_ = np.isin(props.kind, (PropKind.TREE, PropKind.POLE))
        length = size[:, 0]
        width = np.where(round_, size[:, 0], size[:, 1])
        return StaticObstacles(np.asarray(props.center, float).reshape(-1, 2),
                               np.asarray(props.yaw, float), length, width,
                               0.5 * np.hypot(length, width),
                               np.asarray(props.kind) == PropKind.PARKED_CAR)

    def within(self, xy: np.ndarray, reach_m: float) -> np.ndarray:
        """Indices (K,) of the props whose bounding circle comes within `reach_m` m of `xy`."""
        d2 = (self.xy[:, 0] - xy[0]) ** 2 + (self.xy[:, 1] - xy[1]) ** 2
        return np.flatnonzero(d2 < (reach_m + self.radius) ** 2)

    def clearance(self, points: np.ndarray, chunk: int = 256) -> np.ndarray:
        """Distance (M,) m from each of the points (M, 2) to the nearest prop's box (inf
        without props); props are taken `chunk` at a time to bound the memory used."""
        out = np.full(len(points), np.inf)
        for k in range(0, len(self.xy), chunk):
            sl = slice(k, k + chunk)
            d = points[:, None, :] - self.xy[None, sl]  # (M, C, 2)
            c, s = np.cos(self.yaw[sl]), np.sin(self.yaw[sl])
            along = np.abs(d[..., 0] * c + d[..., 1] * s) - self.length[sl] / 2
            across = np.abs(-d[..., 0] * s + d[..., 1] * c) - self.width[sl] / 2
            dist = np.hypot(np.maximum(along, 0.0), np.maximum(across, 0.0))
            out = np.minimum(out, dist.min(axis=1))
        return out


def roll_actors(xy: np.ndarray, heading: np.ndarray, speed: np.ndarray, accel: np.ndarray,
                yaw_rate: np.ndarray, frames: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Constant-action kinematic bicycle for A actors over `frames` steps of dt s.

    Curvature is held (yaw_rate / speed), so the turn tightens or opens with the path driven;
    speed follows the held acceleration and stops at zero. Returns positions (A, F, 2) and
    headings (A, F) at frames 1..F."""
    t = dt * np.arange(1, frames + 1)
    v = speed[:, None]
    a = accel[:, None]
    stop_t = np.where(a < 0, -v / np.minimum(a, -1e-9), np.inf)
    tt = np.minimum(t[None], stop_t)
    s = v * tt + 0.5 * a * tt * tt  # (A, F) distance driven
    kappa = np.clip(yaw_rate / np.maximum(speed, 0.5), -MAX_CURVATURE, MAX_CURVATURE)[:, None]
    h = heading[:, None] + kappa * s
    ds = np.diff(np.concatenate([np.zeros((len(xy), 1)), s], axis=1), axis=1)
    h_mid = h - 0.5 * kappa * ds
    step = ds * np.exp(1j * h_mid)
    z = (xy[:, 0] + 1j * xy[:, 1])[:, None] + np.cumsum(step, axis=1)
    return np.stack([z.real, z.imag], axis=-1), h


def roll_ego(state: EgoState, ego_cfg: EgoConfig, view: RouteView, lon: PID, lat: PID,
             target_kmh: float, frames: int, dt: float, cfg: ExpertConfig,
             steer_scale: float) -> tuple[np.ndarray, np.ndarray]:
    """The ego driven virtually by copies of its PID controllers towards `target_kmh` along the
    route (first waypoint at the speed-dependent distance). Returns positions (F, 2) and
    headings (F,) at frames 1..F."""
    lon, lat = lon.copy(), lat.copy()
    x, y, h, v = state.x, state.y, state.heading, state.speed
    progress = view.progress_m
    out = np.empty((frames, 3))
    for k in range(frames):
        kmh = v * 3.6
        wx, wy = view.point_at(progress + first_waypoint_distance_m(kmh, cfg))
        angle = (math.atan2(wy - y, wx - x) - h + math.pi) % (2 * math.pi) - math.pi
        throttle, steer, brake = pid_control(lon, lat, target_kmh, kmh, angle, steer_scale)
        x0, y0 = x, y
        x, y, h, v, _ = bicycle_step(ego_cfg, x, y, h, v, throttle, steer, brake, dt)
        progress += math.hypot(x - x0, y - y0)
        out[k] = x, y, h
    return out[:, :2], out[:, 2]


def pid_control(lon: PID, lat: PID, target_kmh: float, speed_kmh: float, angle_rad: float,
                steer_scale: float) -> tuple[float, float, float]:
    """Throttle / steer / brake from the two PID controllers.

    Longitudinal: u = PID(target - speed) in km/h; u > 0 is throttle (clipped to [0, 1]),
    u < 0 brakes with -u / BRAKE_PER_U (the paper gives the gains, not the brake mapping: ours,
    so that 5 km/h over the target brakes at 0.3 and a stop from town speed brakes fully); a
    zero target holds the brake fully once nearly stopped. Lateral: PID on the angle (rad) to
    the waypoint, in CARLA steer units, scaled by `steer_scale` to this ego's steering range."""
    u = lon.step(target_kmh - speed_kmh)
    throttle = min(max(u, 0.0), 1.0)
    brake = min(max(-u / BRAKE_PER_U, 0.0), 1.0)
    if target_kmh <= 0.0 and speed_kmh < 1.0:
        throttle, brake = 0.0, 1.0
    steer = min(max(lat.step(angle_rad) * steer_scale, -1.0), 1.0)
    return throttle, steer, brake


def predict_collisions(ego_xy: np.ndarray, ego_h: np.ndarray, ego_len: float, ego_wid: float,
                       xy: np.ndarray, h: np.ndarray, length: np.ndarray, width: np.ndarray,
                       inflate_m: np.ndarray) -> Forecast:
    """Overlap of the ego's future boxes (F,) with each actor's (A, F); an actor's boxes (and
    the ego's against it) grow by `inflate_m` (A,) on every side (the dangerous-agent 3 m rule
    inflates by half of it on both)."""
    first = np.full(len(xy), -1, np.int64)
    if len(xy) == 0:
        return Forecast(first)
    # broad phase: only actors whose bounding circle comes near the ego's at some frame
    reach = 0.5 * (np.hypot(ego_len, ego_wid) + np.hypot(length, width)) + inflate_m
    d2 = np.sum((xy - ego_xy[None]) ** 2, axis=2)  # (A, F)
    near = np.flatnonzero((d2 < reach[:, None] ** 2).any(axis=1))
    if len(near) == 0:
        return Forecast(first)
    g = inflate_m[near, None]
    hit = boxes_overlap(ego_xy[None], ego_h[None], ego_len + g, ego_wid + g, xy[near], h[near],
                        length[near, None] + g, width[near, None] + g)
    any_hit = hit.any(axis=1)
    first[near] = np.where(any_hit, np.argmax(hit, axis=1), -1)
    return Forecast(first)
