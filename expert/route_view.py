"""The ego's view of its dense route: progress, lanes ahead, points at arc lengths, frames."""

from __future__ import annotations

import math

import numpy as np

from sim.route import Route
from sim.types import RoadOption

FINE_M = 0.25  # resolution of `point_at` (m)
INV_FINE = 1.0 / FINE_M


class RouteView:
    """Tracks the ego's progress along a `Route` (M points) by arc length."""

    def __init__(self, route: Route):
        self.route = route
        seg = np.hypot(*np.diff(route.points, axis=0).T)
        self.s = np.concatenate([[0.0], np.cumsum(seg)])  # (M,) m
        self.length = float(self.s[-1])
        self.i = 0  # nearest route point so far
        # the route resampled every FINE_M of arc length, as lists, for O(1) lookups in rollouts
        fine = self.points_at(np.arange(0.0, self.length + FINE_M, FINE_M))
        self._fx = fine[:, 0].tolist()
        self._fy = fine[:, 1].tolist()

    def update(self, xy: np.ndarray, window: int = 40) -> None:
        """Advance the nearest-point index (never backwards) from the ego position."""
        lo, hi = self.i, min(self.i + window, len(self.s))
        d = np.sum((self.route.points[lo:hi] - xy) ** 2, axis=1)
        self.i = lo + int(np.argmin(d))

    @property
    def progress_m(self) -> float:
        return float(self.s[self.i])

    def point_at(self, s: float) -> tuple[float, float]:
        """Route point at arc length s (m), to the nearest FINE_M, clipped to the ends (pure
        Python, for rollouts)."""
        k = min(max(int(s * INV_FINE + 0.5), 0), len(self._fx) - 1)
        return self._fx[k], self._fy[k]

    def points_at(self, s: np.ndarray) -> np.ndarray:
        """Route points (N, 2) at arc lengths s (N,) m (clipped)."""
        p = self.route.points
        return np.stack([np.interp(s, self.s, p[:, 0]), np.interp(s, self.s, p[:, 1])], axis=1)

    def span(self, ahead_m: float) -> slice:
        """Route point indices from the ego to `ahead_m` metres ahead."""
        j = int(np.searchsorted(self.s, self.s[self.i] + ahead_m))
        return slice(self.i, min(j + 1, len(self.s)))


def with_lead_in(route: Route, lead_in_m: float) -> Route:
    """`route` with a straight lead-in of `lead_in_m` m (points 1 m apart, along its first
    heading, with the first point's lane and command) before its first point, so that an ego
    standing behind the start (a parking spot beside the lane, as ParkingExit places it) is
    planned onto the route's lane where it stands instead of towards the route's first point.
    The lead-in's `s` continues the first lane's arc length backwards (negative before 0)."""
    k = int(lead_in_m)
    if k <= 0 or len(route) == 0:
        return route
    back = np.arange(k, 0, -1, dtype=float)  # k .. 1 m before the first point
    h0 = float(route.heading[0])
    pts = route.points[0] - back[:, None] * np.array([math.cos(h0), math.sin(h0)])
    return Route(points=np.concatenate([pts, route.points]),
                 options=np.concatenate([np.full(k, route.options[0]), route.options]),
                 lanes=np.concatenate([np.full(k, route.lanes[0]), route.lanes]),
                 s=np.concatenate([route.s[0] - back, route.s]),
                 heading=np.concatenate([np.full(k, h0), route.heading]))


def to_ego(points: np.ndarray, ego_xy: np.ndarray, ego_heading: float) -> np.ndarray:
    """World points (N, 2) into the ego frame (x forward, y right), m."""
    c, s = math.cos(ego_heading), math.sin(ego_heading)
    d = points - ego_xy
    return np.stack([d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c], axis=1)


def to_world(points: np.ndarray, ego_xy: np.ndarray, ego_heading: float) -> np.ndarray:
    """Ego-frame points (N, 2) (x forward, y right) into the world, m: `to_ego`'s inverse."""
    c, s = math.cos(ego_heading), math.sin(ego_heading)
    return ego_xy + np.stack([points[:, 0] * c - points[:, 1] * s,
                              points[:, 0] * s + points[:, 1] * c], axis=1)


def next_junction(view: RouteView, in_junction: np.ndarray, lookahead_m: float,
                  half_len_m: float, inside: bool) -> tuple[float, RoadOption]:
    """Distance (m) from the ego's front to the next junction entry on the route (0 inside one,
    inf beyond `lookahead_m`) and the command there (else the current point's command).
    in_junction (M,) bool per route point."""
    sl = view.span(lookahead_m)
    route = view.route
    here = RoadOption(int(route.options[view.i]))
    if inside:
        return 0.0, here
    hits = np.flatnonzero(in_junction[sl])
    if len(hits) == 0:
        return math.inf, here
    j = sl.start + int(hits[0])
    return (max(float(view.s[j] - view.progress_m) - half_len_m, 0.0),
            RoadOption(int(route.options[j])))


def route_points(view: RouteView, xy: np.ndarray, heading: float, ahead_m: tuple[float, ...]
                 ) -> np.ndarray:
    """The route points `ahead_m` (k,) m along the route from the ego, in the ego frame
    (k, 2) m."""
    return to_ego(view.points_at(view.progress_m + np.asarray(ahead_m)), xy, heading)
