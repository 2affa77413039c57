"""The route corridor: where background traffic lives during a route run, after the
leaderboard's Background Activity (BA, scenario_runner's background_activity.py).

BA does not fill the town: it keeps vehicles along the ego's route only, and the min-speed
criterion compares the ego with those vehicles. This module models the area BA populates:
- the route's roads: every lane of a road the route drives on, both directions (BA's road
  sources ahead and behind the ego on the ego's lanes and their parallel lanes, and its
  opposite-lane sources on the lanes of the same road), and lanes within `lateral_m` of the
  route running in its direction (a ramp beside a merge). A divided highway's other
  carriageway is a road of its own here, as an OpenDRIVE road of its own is for BA, which
  finds opposite lanes within the road only: it stays empty;
- the junctions on the route: their connectors, the last `junction_entry_m` of every entry
  lane (BA's junction-entry sources, 40 m before the junction) and the first
  `junction_exit_m` of every exit lane;
- junction scenarios (scenarios.registry: those placed at junctions) clear their junction when
  they trigger (`quiet`): its connectors, side entries and side exits leave the corridor;
- a window along the route: a spot counts while its route coordinate (the route arc length of
  the nearest route point; that of the junction's entry point for junction lanes) lies between
  `behind_m` behind and `ahead_m` + `ahead_s` x ego speed ahead of the ego's (BA's road
  radius, beyond which it stops its vehicles ahead); BA removes vehicles that fall behind or
  leave its area, here those more than `despawn_margin_m` outside the window or off the
  corridor.
Not modelled: BA's fixed vehicle counts per source and lane (the pool here holds one vehicle
per `lane_m_per_vehicle` of lane in the window, spawned on free spots anywhere in it) and its
speed control of the vehicles ahead (sim.traffic's module docstring).

Everything is computed per lane polyline point (P points of `LaneTable.points`) once per route,
so that a query over actors is one gather: `member` (P,) bool and `u` (P,) m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.map import Map
from sim.route import Route

CHUNK = 4096  # lane points per block of the nearest-route-point search
LOCATE_BACK, LOCATE_AHEAD = 20, 120  # route points searched around the last ego index


@dataclass(frozen=True)
class CorridorConfig:
    """Where background traffic is spawned and kept in route runs (module docstring; m).

    enabled: restrict traffic to the corridor when the world is reset with a route (False: a
    pool anywhere within `WorldConfig.traffic_radius_m` of the ego, as without a route).
    parallel_cos: cos of the angle between a lane and the route above which a nearby lane
    counts as parallel (0.87: within 30 degrees).
    ahead_m / ahead_s: the window reaches `ahead_m` + `ahead_s` x the ego's speed (m/s) ahead
    of the ego (BA's road radius: 3 x 15 m + 1.7 s x speed) and `behind_m` behind it.
    lane_m_per_vehicle: the pool holds at most one vehicle per this much lane length of free
    spawn spots in the window (BA: 2 ahead and 2 behind per lane 15 m apart within about
    45 m, one every 40 m on opposite lanes, up to 6 per junction entry 15 m apart), and never
    more than `WorldConfig.vehicles_count`.
    """

    enabled: bool = True
    ahead_m: float = 45.0
    ahead_s: float = 1.7
    behind_m: float = 45.0
    lateral_m: float = 20.0
    parallel_cos: float = 0.87
    junction_entry_m: float = 40.0
    junction_exit_m: float = 20.0
    despawn_margin_m: float = 20.0
    lane_m_per_vehicle: float = 40.0


class RouteCorridor:
    """The corridor of one route on one map. P lane points, M route points."""

    def __init__(self, world_map: Map, route: Route, config: CorridorConfig = CorridorConfig()):
        """Classify every lane point: `member` (P,) bool, `u` (P,) route coordinate (m)."""
        self.cfg = config
        self.lt = lt = world_map.lanes
        rz = route.points[:, 0] + 1j * route.points[:, 1]
        self.route_z = rz
        seg = np.abs(np.diff(rz))
        self.route_u = np.concatenate([[0.0], np.cumsum(seg)])
        P, L = len(lt.points), len(lt)
        lane_of = np.repeat(np.arange(L), lt.count)
        s_of = (np.arange(P) - lt.start[lane_of]) * lt.spacing[lane_of]
        route_lanes = np.unique(route.lanes[route.lanes >= 0])
        on_road = np.isin(lt.road, lt.road[route_lanes[lt.junction[route_lanes] < 0]])
        on_road &= lt.junction < 0
        # nearest route point of the points of the route's roads and of those near the route
        lo, hi = route.points.min(axis=0) - config.lateral_m, route.points.max(
            axis=0) + config.lateral_m
        near_box = np.all((lt.points >= lo) & (lt.points <= hi), axis=1)
        cand = np.flatnonzero(on_road[lane_of] | near_box)
        j = np.zeros(len(cand), np.int64)
        dist = np.zeros(len(cand))
        for a in range(0, len(cand), CHUNK):
            d = np.abs(lt.points_z[cand[a:a + CHUNK], None] - rz[None, :])
            j[a:a + CHUNK] = np.argmin(d, axis=1)
            dist[a:a + CHUNK] = d[np.arange(len(d)), j[a:a + CHUNK]]
        cos = np.cos(lt.point_heading[cand] - route.heading[j])
        # along the route from its nearest point (points past either end get u < 0 or u > length)
        rel = (lt.points_z[cand] - rz[j]) * np.exp(-1j * route.heading[j])
        near = (dist <= config.lateral_m) & (cos >= config.parallel_cos)
        geo = cand[on_road[lane_of[cand]] | near]
        self.member = np.zeros(P, bool)
        self.u = np.full(P, np.nan)
        self.member[geo] = True
        self.u[cand] = self.route_u[j] + np.where(
            (j == 0) | (j == len(rz) - 1), rel.real, 0.0)
        # junctions on the route: connectors, entry ends and exit starts at the junction's u
        self.junction_points: dict[int, np.ndarray] = {}  # those points per junction id
        for jid in np.unique(lt.junction[route_lanes]):
            if jid < 0:
                continue
            junction = world_map.junctions[int(jid)]
            u_j = self.route_u[int(np.argmax(lt.junction[route.lanes] == jid))]
            conn = np.asarray(junction.connectors, np.int64)
            exits = lt.successors[conn].ravel()
            exits = np.unique(exits[(exits >= 0)])
            exits = exits[lt.junction[exits] < 0]
            entries = np.asarray(junction.entries, np.int64)
            to_end = lt.length[lane_of] - s_of
            pts = np.concatenate([
                _points(lane_of, s_of, conn, np.inf),
                _points(lane_of, to_end, entries, config.junction_entry_m),
                _points(lane_of, s_of, exits, config.junction_exit_m)])
            pts = pts[~self.member[pts]]
            self.member[pts] = True
            self.u[pts] = u_j
            self.junction_points[int(jid)] = pts
        self.k = 0  # index of the route point nearest to the ego at the last `locate`

    def quiet(self, junction_id: int) -> None:
        """Take a route junction's connectors, side entries and side exits out of the
        corridor (BA's HandleJunctionScenario, which junction scenarios start with: it clears
        the junction and stops its entry sources); the vehicles there go at the next upkeep."""
        pts = self.junction_points.get(int(junction_id))
        if pts is not None:
            self.member[pts] = False

    def locate(self, xy: np.ndarray) -> float:
        """The ego's route coordinate (m) at `xy` (2,): its nearest route point, searched near
        the last one found (the ego moves forward along its route)."""
        a = max(0, self.k - LOCATE_BACK)
        b = min(len(self.route_z), self.k + LOCATE_AHEAD)
        self.k = a + int(np.argmin(np.abs(self.route_z[a:b] - complex(xy[0], xy[1]))))
        return self.ego_u

    @property
    def ego_u(self) -> float:
        """The ego's route coordinate (m) found by the last `locate`."""
        return float(self.route_u[self.k])

    def capacity(self, spots: np.ndarray, spot_lane: np.ndarray, count: int) -> int:
        """How many vehicles the pool holds: `count` at most, one per `lane_m_per_vehicle` of
        the lane length covered by the spawn `spots` ((C,) bool) on lanes `spot_lane` (C,)."""
        lane_m = float(self.lt.spacing[spot_lane[spots]].sum())
        return min(count, math.ceil(lane_m / self.cfg.lane_m_per_vehicle))

    def inside(self, lane: np.ndarray, s: np.ndarray, u_ego: float, ego_speed: float,
               margin_m: float = 0.0) -> np.ndarray:
        """Whether spots at arc length `s` (N,) m on lanes `lane` (N,) lie in the corridor
        within the window around the ego's route coordinate `u_ego` (m) at its speed
        `ego_speed` (m/s), widened by `margin_m` at both ends: (N,) bool."""
        lt = self.lt
        i = lt.start[lane] + np.minimum((s * lt.inv_spacing[lane]).astype(np.int64),
                                        lt.count[lane] - 1)
        du = self.u[i] - u_ego
        cfg = self.cfg
        return self.member[i] & (du >= -cfg.behind_m - margin_m) & (
            du <= cfg.ahead_m + cfg.ahead_s * ego_speed + margin_m)


def _points(lane_of: np.ndarray, dist: np.ndarray, lanes: np.ndarray, max_m: float
            ) -> np.ndarray:
    """Packed point indices of `lanes` whose distance `dist` (P,) m (from the lane's start, or
    to its end) is at most `max_m` m (`lane_of` (P,): each point's lane)."""
    return np.flatnonzero(np.isin(lane_of, lanes) & (dist <= max_m))
