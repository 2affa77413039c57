"""The emergency brake of the CoT drivers (agent.driver.DriverConfig `aeb`): what the LiDAR
sees on and beside the planned path, tracked from scan to scan, caps the target speed, so the
car stops for what the learned heads miss (a stopped car ahead, a pedestrian stepping onto the
path). The CoT stays the model's.

Every `every_ticks` ticks a scan's returns (ego frame: x forward, y right, m) are read
against the path (the planned waypoints from the ego's centre, agent.driver.path_arc) and its
corridor (within the ego's half width + min(`margin_m`, `margin_s` * speed) of it: a car
squeezes past a parked one slowly):

- the gap (`GapTrack`): the arc length from the front bumper to the nearest return in the
  corridor, up to `range_m`, and, where it continues the last scan's, its speed along the
  path and how hard that speed drops (a gap that shrank by more than the ego's own travel, or
  grew by more than 1 m, is a new return, its speed unknown);
- movers (`Movers`, with `movers`): blobs of returns (connected cells of a 0.25 m grid) no
  larger than `mover_max_m` a side (pedestrians, cyclists), matched to the last scan's by
  nearest centroid: their velocity in the world. One seen in two scans or more, moving at
  `mover_min_mps` or faster, outside the corridor (with the full `margin_m`) now, whose
  straight-line forecast over `horizon_s` puts it in the corridor where the ego is then (at
  its speed now), counts as a standing return at that arc (`crossing_gap`). A mover already
  in the corridor (a car ahead seen from behind) is the gap track's.

The cap (`GapTrack.cap_mps`): the highest speed from which the ego, reacting after `react_s`
and braking at `decel_mps2`, stops `gap_m` short of where the tracked return would stop if it
braked now at `decel_mps2`, or harder where its speed drops faster (the longitudinal safe
distance of RSS, Shalev-Shwartz et al. 2017). Above it the driver brakes fully. A return seen
in one scan only brakes fully only when even `emergency_mps2` from the ego's own speed would
not stop in time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from agent.corridor import path_arc
from expert.route_view import to_ego

NEWEST = 0.7  # weight of the newest scan in a tracked speed or deceleration
TRACK_TOL_M = 1.0  # a gap shorter by the ego's travel + this, or longer by this, is a new return
CELL_M = 0.25  # grid of the mover blobs
SIDE_M = 12.0  # movers are looked for this far to each side of the ego
GATE_M = 0.5  # a blob continues a mover within this + `GATE_MPS` * dt of its last centroid
GATE_MPS = 6.0


@dataclass(frozen=True)
class EmergencyConfig:
    """The emergency brake's parameters (module docstring); distances m, speeds m/s, times s."""

    every_ticks: int = 2
    range_m: float = 40.0
    margin_m: float = 0.5
    margin_s: float = 0.1
    gap_m: float = 2.0
    react_s: float = 0.2
    decel_mps2: float = 4.0
    emergency_mps2: float = 6.0
    movers: bool = True
    horizon_s: float = 3.0
    mover_min_mps: float = 0.8
    mover_max_m: float = 2.0

    def __post_init__(self) -> None:
        if self.every_ticks < 1:
            raise ValueError(f"EmergencyConfig: every_ticks {self.every_ticks} must be >= 1")
        for name in ("range_m", "decel_mps2", "emergency_mps2", "horizon_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"EmergencyConfig: {name} {getattr(self, name)} must be > 0")


def stoppable_mps(free_m: float, decel_mps2: float, react_s: float) -> float:
    """The highest closing speed (m/s) from which a car that keeps it for `react_s` and then
    brakes at `decel_mps2` stops within `free_m` (0 when `free_m` <= 0): the root of
    v * react_s + v^2 / (2 * decel_mps2) = free_m."""
    if free_m <= 0.0:
        return 0.0
    return decel_mps2 * (math.sqrt(react_s ** 2 + 2.0 * free_m / decel_mps2) - react_s)


@dataclass(frozen=True)
class GapTrack:
    """The nearest return on the path: its gap from the front bumper (m, inf: none), speed
    along the path (m/s, None: seen in one scan only), deceleration (m/s^2, >= 0) and the
    world time of its scan (s)."""

    gap_m: float = math.inf
    speed_mps: float | None = None
    decel_mps2: float = 0.0
    t_s: float = 0.0

    def update(self, gap_m: float, ego_speed_mps: float, t_s: float) -> GapTrack:
        """The track after a scan at `t_s` that saw the nearest return at `gap_m`."""
        dt = t_s - self.t_s
        same = math.isfinite(gap_m) and math.isfinite(self.gap_m) and dt > 0 and (
            -ego_speed_mps * dt - TRACK_TOL_M <= gap_m - self.gap_m <= TRACK_TOL_M)
        if not same:
            return GapTrack(gap_m, None, 0.0, t_s)
        raw = ego_speed_mps - (self.gap_m - gap_m) / dt
        if self.speed_mps is None:
            return GapTrack(gap_m, raw, 0.0, t_s)
        speed = (1.0 - NEWEST) * self.speed_mps + NEWEST * raw
        decel = max((self.speed_mps - speed) / dt, 0.0)
        return GapTrack(gap_m, speed, (1.0 - NEWEST) * self.decel_mps2 + NEWEST * decel, t_s)

    def cap_mps(self, ego_speed_mps: float, t_s: float, cfg: EmergencyConfig
                ) -> tuple[float, bool]:
        """(the speed cap at `t_s` (m/s; inf: none), whether to brake fully) (module
        docstring); the gap is carried forward from the scan at the speeds of both."""
        if not math.isfinite(self.gap_m):
            return math.inf, False
        ahead = max(self.speed_mps or 0.0, 0.0)
        free = self.gap_m - (ego_speed_mps - ahead) * (t_s - self.t_s) - cfg.gap_m
        if self.speed_mps is None:
            late = ego_speed_mps > stoppable_mps(free, cfg.emergency_mps2, cfg.react_s)
            return (0.0 if late else math.inf), late
        ahead_stop = ahead ** 2 / (2.0 * max(cfg.decel_mps2, self.decel_mps2))
        cap = stoppable_mps(free + ahead_stop, cfg.decel_mps2, cfg.react_s)
        return cap, ego_speed_mps > cap


def blobs(points: np.ndarray, range_m: float, max_side_m: float) -> np.ndarray:
    """Centroids (M, 2) of the blobs of `points` (N, 2) (ego frame, m) ahead of the ego's
    centre, up to `range_m` + 5 m ahead and `SIDE_M` to each side: connected cells of a
    `CELL_M` grid (8-neighbours), those no larger than `max_side_m` a side."""
    keep = (points[:, 0] >= 0.0) & (points[:, 0] < range_m + 5.0) & (
        np.abs(points[:, 1]) < SIDE_M)
    p = points[keep]
    if not len(p):
        return np.zeros((0, 2))
    ix = (p[:, 0] / CELL_M).astype(np.int64)
    iy = ((p[:, 1] + SIDE_M) / CELL_M).astype(np.int64)
    grid = np.zeros((int(ix.max()) + 1, round(2 * SIDE_M / CELL_M) + 1), np.uint8)
    grid[ix, iy] = 1
    n, labels, stats, _ = cv2.connectedComponentsWithStats(grid, connectivity=8)
    lab = labels[ix, iy]
    count = np.bincount(lab, minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        cx = np.bincount(lab, weights=p[:, 0], minlength=n) / count
        cy = np.bincount(lab, weights=p[:, 1], minlength=n) / count
    small = (stats[:, cv2.CC_STAT_WIDTH] * CELL_M <= max_side_m) & (
        stats[:, cv2.CC_STAT_HEIGHT] * CELL_M <= max_side_m) & (count > 0)
    small[0] = False  # the background
    return np.stack([cx[small], cy[small]], axis=1)


@dataclass(frozen=True)
class Movers:
    """Small blobs tracked from scan to scan: world centroids (M, 2) m, velocities (M, 2) m/s,
    scans seen (M,), and the world time of the last scan (s)."""

    xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    vel: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    seen: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    t_s: float = 0.0

    def update(self, xy: np.ndarray, t_s: float) -> Movers:
        """The movers after a scan at `t_s` whose blobs lie at world `xy` (M, 2): each blob
        continues the nearest last mover within the gate (module constants), else is new."""
        dt = t_s - self.t_s
        vel, seen = np.zeros_like(xy), np.ones(len(xy), np.int64)
        if len(xy) and len(self.xy) and dt > 0:
            d = np.hypot(*(xy[:, None, :] - self.xy[None]).transpose(2, 0, 1))  # (M, K)
            k = np.argmin(d, axis=1)
            hit = d[np.arange(len(xy)), k] < GATE_M + GATE_MPS * dt
            raw = (xy[hit] - self.xy[k[hit]]) / dt
            fresh = self.seen[k[hit]] == 1  # a first velocity: no earlier one to blend
            vel[hit] = np.where(fresh[:, None], raw,
                                (1.0 - NEWEST) * self.vel[k[hit]] + NEWEST * raw)
            seen[hit] = self.seen[k[hit]] + 1
        return Movers(np.asarray(xy, np.float64), vel, seen, t_s)


def crossing_gap(movers: Movers, ego_xy: np.ndarray, ego_heading: float, ego_speed_mps: float,
                 path: np.ndarray, half_length_m: float, half_width_m: float,
                 cfg: EmergencyConfig) -> float:
    """The gap (m from the front bumper; inf: none) of the nearest place on the path where a
    mover's straight-line forecast meets the ego (module docstring). `path` (K, 2) in the ego
    frame; `half_width_m` the corridor's half width."""
    moving = (movers.seen >= 2) & (np.hypot(*movers.vel.T) >= cfg.mover_min_mps)
    if not moving.any():
        return math.inf
    t = np.arange(0.0, cfg.horizon_s + 1e-9, 0.1)  # (T,)
    world = movers.xy[moving][:, None] + movers.vel[moving][:, None] * t[None, :, None]
    ego_pts = to_ego(world.reshape(-1, 2), ego_xy, ego_heading)
    reach = half_length_m + ego_speed_mps * cfg.horizon_s + 1.5
    arc = path_arc(ego_pts, path, half_width_m, reach).reshape(world.shape[:2])  # (M, T)
    front = half_length_m + ego_speed_mps * t  # the ego's bumper along the path at t
    meet = np.isfinite(arc) & (arc >= front - 2.0 * half_length_m - 0.5) & (arc <= front + 1.5)
    meet &= ~np.isfinite(arc[:, :1])  # one in the corridor now is the gap track's
    if not meet.any():
        return math.inf
    return float(max(arc[meet].min() - half_length_m, 0.0))


def standing_cap_mps(gap_m: float, cfg: EmergencyConfig) -> float:
    """The speed cap (m/s) for a standing return `gap_m` ahead of the bumper."""
    return stoppable_mps(gap_m - cfg.gap_m, cfg.decel_mps2, cfg.react_s)


__all__ = ["EmergencyConfig", "GapTrack", "Movers", "blobs", "crossing_gap",
           "standing_cap_mps", "stoppable_mps"]
