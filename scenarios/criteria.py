"""Leaderboard-2.0 criteria: objects that watch the world each tick (20 Hz) and record
`Infraction`s, plus the route-level monitors (route completion, deviation, blocked, timeout)
that end a route early.

Every criterion has `update(world, events)` (called after each `World.step` with the
collision events it returned) and `finish(world)` (called once when the route ends) and keeps
its infractions in `.infractions`. `Criteria` bundles them all; `Criteria.update` returns the
termination reason once the route must end ("" while it goes on).

The rules (REFERENCE.md section 4; names of the kinds are the leaderboard's):

- collisions_pedestrian / collisions_vehicle / collisions_layout: a `CollisionEvent` involving
  the ego (id 0), by the other side's `ActorKind` (PEDESTRIAN; VEHICLE or BICYCLE, parked-car
  props included; STATIC). None counted while the ego moves below `min_collision_speed_mps`
  (0.1 m/s). Events with the same other actor are merged when they come within `merge_s` (5 s)
  of the previous event with that actor (merged events refresh that time, so a long push counts
  once) or within `merge_m` (5 m) of where the counted collision with it happened.
- red_light: the ego's front bumper point crosses a light's stop line (segment test between the
  bumper's positions before and after a tick), moving along the light's lane, while the light is
  RED.
- stop_infraction: the ego is "inside" a stop sign's zone while its footprint extended forward
  by `stop_box_ahead_m` (3 m, the expert's low-speed safety box, expert.hazards.SafetyBox)
  overlaps the sign's trigger volume; a sign counts only once the ego has been inside its zone
  while on the sign's lane. Leaving the zone without having been below `stop_speed_mps`
  (0.1 m/s) inside it is one infraction.
- outside_route_lanes: distance driven (m) while the ego's centre is farther from the dense
  route than the route lane's half width plus `off_route_margin_m` and it is not on a parallel
  lane of the route (a same-direction driving lane beside the route's lane at the nearest route
  point or up to 5 points before or after it, `LaneTable.left` / `right` chains, with its
  centre within that lane's half width plus the margin): as CARLA's OutsideRouteLanesTest,
  which only counts driving outside the driving lanes or against their direction, so that a
  lane change to let an emergency vehicle pass (YieldToEmergencyVehicle) is no infraction.
  Reported once at the end as `value` = percentage of the route length (the multiplier is
  1 - value / 100). Not counted while a scenario's `suspends_off_route` is true (see
  `ScenarioLike`).
- min_speed_infractions (the leaderboard's MinimumSpeedRouteTest, 4 checkpoints): each tick
  with any background traffic (non-ego vehicles and bicycles of role 0 or 3, i.e. what
  `World` keeps around the ego, as CARLA's background activity does; standing ones count,
  scenario actors do not) adds the ego's speed and the mean speed of all of that traffic.
  A checkpoint closes once the progress along the route has grown by more than the route
  length / `min_speed_checkpoints` since the last one; the last one closes at the route's end
  only when the progress passed `min_speed_last_pct` (95 %) of the route. A closed checkpoint
  whose `value` = 100 * ego mean / traffic mean (rounded to 0.01) is below 100 is one
  infraction (multiplier 1 - 0.3 (1 - value / 100)); no traffic sampled counts as 100.
- yield_emergency_vehicle_infractions (a hook with a fixed rule): an actor with role 2
  (emergency vehicle) on the ego's lane, behind it by 0 to `yield_distance_m` (15 m, lane arc
  length), continuously for more than `yield_time_s` (5 s): one infraction per vehicle.
- scenario_timeouts: a scenario object's `timed_out` turning true: one infraction per scenario.
- Route end (no IS penalty; they only stop the route, keeping the RC reached): route_dev (the
  ego farther than `deviation_m` = 30 m from the route), vehicle_blocked (below
  `blocked_speed_mps` = 0.1 m/s for `blocked_s` = 180 s), route_timeout (the simulated time
  passes `route_timeout_s(route length)` = length / `timeout_speed_mps` (2 m/s) +
  `timeout_extra_s` (60 s)). Each is also recorded as an infraction for the results.
- Route completion RC (%): the largest progress along the dense route (arc length of the
  nearest route point, searched in a window ahead of the last one, while the ego is on the
  route or on a parallel lane of it as for outside_route_lanes) over the route length. The
  route is completed at RC > 99 % with the ego within 10 m of the route's end.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar, Protocol

import numpy as np

from sim.geometry import boxes_overlap, segments_intersect
from sim.route import Route
from sim.types import BACKGROUND_ROLES, ActorKind, LightState, Role

COLLISION_PEDESTRIAN = "collisions_pedestrian"
COLLISION_VEHICLE = "collisions_vehicle"
COLLISION_LAYOUT = "collisions_layout"
RED_LIGHT = "red_light"
STOP_SIGN = "stop_infraction"
OUTSIDE_ROUTE = "outside_route_lanes"
MIN_SPEED = "min_speed_infractions"
YIELD_EMERGENCY = "yield_emergency_vehicle_infractions"
SCENARIO_TIMEOUT = "scenario_timeouts"
ROUTE_DEVIATION = "route_dev"
VEHICLE_BLOCKED = "vehicle_blocked"
ROUTE_TIMEOUT = "route_timeout"

INFRACTION_KINDS: tuple[str, ...] = (
    COLLISION_PEDESTRIAN, COLLISION_VEHICLE, COLLISION_LAYOUT, RED_LIGHT, STOP_SIGN,
    OUTSIDE_ROUTE, MIN_SPEED, YIELD_EMERGENCY, SCENARIO_TIMEOUT, ROUTE_DEVIATION,
    VEHICLE_BLOCKED, ROUTE_TIMEOUT)

# termination reasons (RunResult.termination / results.json "termination")
COMPLETED = "completed"
MAX_TIME = "max_time"
AGENT_CRASHED = "agent_crashed"  # the driver raised or timed out: scored on what it drove
CRASHED = "crashed"  # the route's run itself raised (the simulation): no criteria ran
TERMINATIONS: tuple[str, ...] = (COMPLETED, ROUTE_DEVIATION, VEHICLE_BLOCKED, ROUTE_TIMEOUT,
                                 MAX_TIME, AGENT_CRASHED, CRASHED)


@dataclass(frozen=True)
class Infraction:
    """One infraction: its kind (one of `INFRACTION_KINDS`), simulated time `t_s` (s), the
    ego's position `xy` (m, world), the other actors' ids (`actors`; static props negative),
    a human-readable `detail` and, for the share-type kinds (outside_route_lanes,
    min_speed_infractions), `value`: a percentage (see the module docstring)."""

    kind: str
    t_s: float
    xy: tuple[float, float]
    actors: tuple[int, ...] = ()
    detail: str = ""
    value: float | None = None

    def to_dict(self) -> dict:
        return {"kind": self.kind, "t_s": round(float(self.t_s), 3),
                "xy": [round(float(self.xy[0]), 3), round(float(self.xy[1]), 3)],
                "actors": [int(a) for a in self.actors], "detail": self.detail,
                "value": None if self.value is None else float(self.value)}

    @staticmethod
    def from_dict(d: dict) -> Infraction:
        return Infraction(d["kind"], float(d["t_s"]), (float(d["xy"][0]), float(d["xy"][1])),
                          tuple(int(a) for a in d["actors"]), d.get("detail", ""),
                          d.get("value"))


@dataclass(frozen=True)
class CriteriaConfig:
    """Thresholds of the criteria (m, s, m/s). Defaults are the leaderboard's where it has one
    and documented choices of ours otherwise (see the module docstring). A JSON file of any
    subset of them loads with `sim.fields.from_file(CriteriaConfig, path)`."""

    min_collision_speed_mps: float = 0.1
    merge_s: float = 5.0
    merge_m: float = 5.0
    stop_speed_mps: float = 0.1
    stop_box_ahead_m: float = 3.0
    off_route_margin_m: float = 1.0
    min_speed_checkpoints: int = 4
    min_speed_last_pct: float = 95.0
    yield_distance_m: float = 15.0
    yield_time_s: float = 5.0
    deviation_m: float = 30.0
    blocked_speed_mps: float = 0.1
    blocked_s: float = 180.0
    timeout_speed_mps: float = 2.0
    timeout_extra_s: float = 60.0
    route_timeout_override_s: float | None = None  # fixed route timeout instead of the formula
    completion_pct: float = 99.0
    completion_end_m: float = 10.0
    progress_window_m: int = 40  # route points searched ahead of the last progress point
    # False: only the route-end monitors run (route progress with its deviation and off-route
    # distance, blocked, the route timeout), so a run ends exactly when it would with every
    # criterion but records no other infraction (dataset generation needs no scores)
    infractions: bool = True

    def route_timeout_s(self, route_length_m: float) -> float:
        """Route timeout (s): length / timeout_speed_mps + timeout_extra_s unless overridden."""
        if self.route_timeout_override_s is not None:
            return float(self.route_timeout_override_s)
        return route_length_m / self.timeout_speed_mps + self.timeout_extra_s


class ScenarioLike(Protocol):
    """What the criteria need of a scenario: whether it timed out (the scenario decides).
    A scenario may also have `suspends_off_route` (bool, read each tick; absent: False): true
    while the off-route distance must not count (the leaderboard's scenarios switch its
    OutsideRouteLanesTest off so, e.g. ParkingExit while the ego leaves its parking spot)."""

    @property
    def timed_out(self) -> bool: ...


def _ego_xy(world) -> tuple[float, float]:
    return (float(world.ego.x), float(world.ego.y))


class Criterion:
    """Base: `update(world, events)` each tick, `finish(world)` once; `infractions` list."""

    def __init__(self) -> None:
        self.infractions: list[Infraction] = []

    def update(self, world, events: Sequence) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def finish(self, world) -> None:
        return None


class CollisionCriterion(Criterion):
    """Collisions of the ego with pedestrians, vehicles and static things (merged)."""

    KIND_OF: ClassVar[dict[ActorKind, str]] = {
        ActorKind.PEDESTRIAN: COLLISION_PEDESTRIAN, ActorKind.VEHICLE: COLLISION_VEHICLE,
        ActorKind.BICYCLE: COLLISION_VEHICLE, ActorKind.STATIC: COLLISION_LAYOUT}

    def __init__(self, cfg: CriteriaConfig):
        super().__init__()
        self.cfg = cfg
        self.last_t: dict[int, float] = {}  # other id -> time of its last event (counted or not)
        self.where: dict[int, list[tuple[float, float]]] = {}  # other id -> counted positions

    def update(self, world, events: Sequence) -> None:
        for ev in events:
            if ev.id_a == 0:
                other, kind, ego_v = ev.id_b, ev.kind_b, ev.speed_a_mps
            elif ev.id_b == 0:
                other, kind, ego_v = ev.id_a, ev.kind_a, ev.speed_b_mps
            else:
                continue
            if ego_v < self.cfg.min_collision_speed_mps:
                continue
            t = float(ev.t_s)
            prev_t = self.last_t.get(other)
            self.last_t[other] = t
            if prev_t is not None and t - prev_t <= self.cfg.merge_s:
                continue
            xy = (float(ev.xy[0]), float(ev.xy[1]))
            if any(math.hypot(xy[0] - p[0], xy[1] - p[1]) <= self.cfg.merge_m
                   for p in self.where.get(other, ())):
                continue
            self.where.setdefault(other, []).append(xy)
            k = self.KIND_OF[ActorKind(int(kind))]
            self.infractions.append(Infraction(
                k, t, xy, (int(other),),
                f"ego at {ego_v:.2f} m/s hit {ActorKind(int(kind)).name.lower()} {other}"))


class RedLightCriterion(Criterion):
    """The ego's front bumper crossing a RED light's stop line along the light's lane.
    Vectorised over all lights of the map (one segment test per tick)."""

    def __init__(self, world) -> None:
        super().__init__()
        m = world.map
        self.half_len = world.config.ego.length_m / 2
        n = len(m.lights)
        self.a = np.array([x.stop_line[0] for x in m.lights]).reshape(n, 2)
        self.b = np.array([x.stop_line[1] for x in m.lights]).reshape(n, 2)
        lt = m.lanes
        head = []
        for x in m.lights:
            _, h = lt.pose(np.array([x.lane_id]), np.array([x.stop_s]))
            head.append(float(h[0]))
        self.dir = np.stack([np.cos(head), np.sin(head)], axis=1).reshape(n, 2)
        self.mid = (self.a + self.b) / 2
        # a tick moves the front well under 5 m: only lines that close to it are tested
        self.reach2 = (np.hypot(*(self.b - self.a).T) / 2 + 5.0) ** 2
        self.prev = self._front(world)

    def _front(self, world) -> np.ndarray:
        e = world.ego
        return np.array([e.x + self.half_len * math.cos(e.heading),
                         e.y + self.half_len * math.sin(e.heading)])

    def update(self, world, events: Sequence) -> None:
        front = self._front(world)
        prev, self.prev = self.prev, front
        near = np.flatnonzero(((self.mid - front) ** 2).sum(axis=1) <= self.reach2)
        if len(near) == 0:
            return
        hit = segments_intersect(prev[None], front[None], self.a[near], self.b[near])[0]
        forward = self.dir[near] @ (front - prev) > 0
        red = np.asarray(world.light_state)[near] == LightState.RED
        for lid in near[hit & forward & red]:
            self.infractions.append(Infraction(
                RED_LIGHT, float(world.t), _ego_xy(world), (),
                f"crossed the stop line of light {int(lid)} on red"))


class StopSignCriterion(Criterion):
    """Leaving a stop sign's zone (ego footprint + `stop_box_ahead_m` overlapping the trigger)
    without having been below `stop_speed_mps` in it. Vectorised over all signs."""

    def __init__(self, world, cfg: CriteriaConfig) -> None:
        super().__init__()
        self.cfg = cfg
        m = world.map
        n = len(m.stop_signs)
        self.center = np.array([s.trigger.center for s in m.stop_signs]).reshape(n, 2)
        self.yaw = np.array([s.trigger.yaw for s in m.stop_signs], float)
        ext = np.array([s.trigger.half_extent for s in m.stop_signs]).reshape(n, 2) * 2
        self.length, self.width = ext[:, 0], ext[:, 1]
        self.lane = np.array([s.lane_id for s in m.stop_signs], np.int64)
        self.ego_len = world.config.ego.length_m
        self.ego_w = world.config.ego.width_m
        # bounding-circle prefilter: trigger half diagonal + the extended ego's half diagonal
        ego_half = np.hypot(self.ego_len + cfg.stop_box_ahead_m, self.ego_w) / 2
        self.reach2 = (np.hypot(self.length, self.width) / 2 + ego_half + 0.5) ** 2
        self.inside = np.zeros(n, bool)
        self.armed = np.zeros(n, bool)  # inside while on the sign's lane
        self.stopped = np.zeros(n, bool)

    def zone(self, world) -> np.ndarray:
        """(n_signs,) bool: the ego's extended footprint overlaps each sign's trigger."""
        e = world.ego
        ahead = self.cfg.stop_box_ahead_m
        c = np.array([e.x, e.y]) + ahead / 2 * np.array([math.cos(e.heading),
                                                          math.sin(e.heading)])
        out = np.zeros(len(self.lane), bool)
        near = np.flatnonzero(((self.center - c) ** 2).sum(axis=1) <= self.reach2)
        if len(near):
            out[near] = boxes_overlap(c[None], np.float64(e.heading), self.ego_len + ahead,
                                      self.ego_w, self.center[near], self.yaw[near],
                                      self.length[near], self.width[near])
        return out

    def update(self, world, events: Sequence) -> None:
        if len(self.lane) == 0:
            return
        now = self.zone(world)
        if not (now.any() or self.inside.any()):
            return
        self.armed |= now & (self.lane == world.ego_lane)
        self.stopped |= now & (world.ego.speed < self.cfg.stop_speed_mps)
        left = self.inside & ~now
        self.inside = now
        for sid in np.flatnonzero(left & self.armed & ~self.stopped):
            self.infractions.append(Infraction(
                STOP_SIGN, float(world.t), _ego_xy(world), (),
                f"left the zone of stop sign {int(sid)} without stopping"))
        self.armed &= ~left
        self.stopped &= ~left


PARALLEL_LANES = 4  # lanes walked on each side of the route's lane for a parallel lane
ROUTE_LANES_NEAR = 5  # route points on each side of the nearest one whose lanes count


def on_parallel_lane(lanes, route_lane: int, lane: int, d_m: float, margin_m: float) -> bool:
    """Whether `lane` (with the ego `d_m` m right of its centre) is a same-direction driving
    lane beside `route_lane` (up to PARALLEL_LANES over, through `LaneTable.left` / `right`)
    and the ego is on it (|d_m| within its half width plus `margin_m`)."""
    if lane < 0 or route_lane < 0 or lane == route_lane or \
            abs(d_m) > float(lanes.width[lane]) / 2 + margin_m:
        return False
    for side in (lanes.left, lanes.right):
        k = route_lane
        for _ in range(PARALLEL_LANES):
            k = int(side[k])
            if k < 0:
                break
            if k == lane:
                return True
    return False


class RouteProgress(Criterion):
    """Route completion, off-route distance and route deviation from the ego's distance to the
    dense route (nearest point in a window ahead of the progress point); a parallel lane of the
    route counts as on it (module docstring)."""

    def __init__(self, world, route: Route, cfg: CriteriaConfig,
                 scenarios: Sequence[ScenarioLike] = ()) -> None:
        super().__init__()
        self.cfg = cfg
        self.scenarios = list(scenarios)
        self.points = np.asarray(route.points, float)
        seg = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        self.arc = np.concatenate([[0.0], np.cumsum(seg)])
        self.length_m = float(self.arc[-1]) if len(self.arc) else 0.0
        self.lanes = world.map.lanes
        self.route_lanes = np.asarray(route.lanes)
        self.half_width = self.lanes.width[np.maximum(route.lanes, 0)] / 2
        self.i = 0
        self.dist_m = 0.0
        self.on_route = True
        self.off_m = 0.0
        self.driven_m = 0.0
        self.prev_xy = np.array([world.ego.x, world.ego.y])
        self.deviated = False
        self._locate(world, self.prev_xy)

    def _locate(self, world, xy: np.ndarray) -> None:
        lo = max(self.i - 5, 0)
        hi = min(self.i + self.cfg.progress_window_m, len(self.points))
        d = np.hypot(*(self.points[lo:hi] - xy).T)
        j = int(np.argmin(d))
        self.dist_m = float(d[j])
        self.near = lo + j
        margin = self.cfg.off_route_margin_m
        self.on_route = self.dist_m <= self.half_width[lo + j] + margin
        if not self.on_route:
            # the route's lanes around the nearest point: the ego beside the route may be on a
            # lane segment next to the route's previous or next one
            lanes = np.unique(self.route_lanes[max(lo + j - ROUTE_LANES_NEAR, 0):
                                               lo + j + ROUTE_LANES_NEAR + 1])
            self.on_route = any(on_parallel_lane(self.lanes, int(k), int(world.ego_lane),
                                                 float(world.ego_d), margin) for k in lanes)
        if self.on_route:
            self.i = max(self.i, lo + j)  # progress only counts on the route

    @property
    def progress_m(self) -> float:
        """Arc length (m) of the progress point along the route."""
        return float(self.arc[self.i])

    @property
    def rc_pct(self) -> float:
        """Route completion (%)."""
        return 100.0 if self.length_m <= 0 else 100.0 * self.progress_m / self.length_m

    def end_distance_m(self, world) -> float:
        return float(np.hypot(*(self.points[-1] - np.array([world.ego.x, world.ego.y]))))

    def completed(self, world) -> bool:
        return (self.rc_pct > self.cfg.completion_pct
                and self.end_distance_m(world) <= self.cfg.completion_end_m)

    def update(self, world, events: Sequence) -> None:
        xy = np.array([world.ego.x, world.ego.y])
        step = float(np.hypot(*(xy - self.prev_xy)))
        self.prev_xy = xy
        self.driven_m += step
        self._locate(world, xy)
        if not self.on_route and not any(
                getattr(sc, "suspends_off_route", False) for sc in self.scenarios):
            self.off_m += step
        if self.dist_m > self.cfg.deviation_m and not self.deviated:
            self.deviated = True
            self.infractions.append(Infraction(
                ROUTE_DEVIATION, float(world.t), _ego_xy(world), (),
                f"{self.dist_m:.1f} m from the route"))

    @property
    def off_route_pct(self) -> float:
        """Distance driven off the route (% of the route length, at most 100)."""
        return 0.0 if self.length_m <= 0 else min(100.0, 100.0 * self.off_m / self.length_m)

    def finish(self, world) -> None:
        if self.off_m > 0:
            pct = self.off_route_pct
            self.infractions.append(Infraction(
                OUTSIDE_ROUTE, float(world.t), _ego_xy(world), (),
                f"{self.off_m:.1f} m driven off the route", round(pct, 4)))


class MinSpeedCriterion(Criterion):
    """Ego mean speed against the background traffic's mean speed, per route checkpoint (the
    leaderboard's MinimumSpeedRouteTest; rules in the module docstring)."""

    def __init__(self, progress: RouteProgress, cfg: CriteriaConfig) -> None:
        super().__init__()
        self.progress, self.cfg = progress, cfg
        self.checkpoint_m = progress.length_m / max(1, cfg.min_speed_checkpoints)
        self.last_m = 0.0  # progress (m) where the last checkpoint closed
        self.part = 0
        self._reset_sums()

    def _reset_sums(self) -> None:
        self.ego_sum = 0.0
        self.traffic_sum = 0.0
        self.n = 0

    def _close(self, world) -> None:
        if self.n > 0 and self.traffic_sum > 0:
            ego, traffic = self.ego_sum / self.n, self.traffic_sum / self.n
            value = round(100.0 * ego / traffic, 2)
            if value < 100.0:
                self.infractions.append(Infraction(
                    MIN_SPEED, float(world.t), _ego_xy(world), (),
                    f"checkpoint {self.part}: ego {ego:.2f} m/s vs traffic {traffic:.2f} m/s",
                    value))
        self.part += 1
        self._reset_sums()

    def update(self, world, events: Sequence) -> None:
        done_m = self.progress.progress_m
        if done_m - self.last_m > self.checkpoint_m:
            self._close(world)
            self.last_m = done_m
        a = world.actors()
        traffic = ((a.id != 0) & np.isin(a.role, BACKGROUND_ROLES)
                   & ((a.kind == ActorKind.VEHICLE) | (a.kind == ActorKind.BICYCLE)))
        if traffic.any():
            self.ego_sum += float(world.ego.speed)
            self.traffic_sum += float(a.speed[traffic].mean())
            self.n += 1

    def finish(self, world) -> None:
        length = self.progress.length_m
        if length <= 0 or 100.0 * self.progress.progress_m / length > self.cfg.min_speed_last_pct:
            self._close(world)


class YieldEmergencyCriterion(Criterion):
    """Emergency vehicles (role 2) kept behind the ego on its lane (0 to `yield_distance_m` m
    of lane arc length behind) for more than `yield_time_s` s: one infraction per vehicle."""

    def __init__(self, cfg: CriteriaConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.since: dict[int, float] = {}
        self.done: set[int] = set()

    def update(self, world, events: Sequence) -> None:
        a = world.actors()
        ev = a.role == Role.EMERGENCY
        if not ev.any() and not self.since:
            return
        lane = world.ego_lane
        gap = world.ego_s - a.s
        behind = ev & (lane >= 0) & (a.lane == lane) & (gap > 0) & (
            gap <= self.cfg.yield_distance_m)
        now = {int(i) for i in a.id[behind]}
        t = float(world.t)
        self.since = {i: self.since.get(i, t) for i in now}
        for i, t0 in self.since.items():
            if i not in self.done and t - t0 > self.cfg.yield_time_s:
                self.done.add(i)
                self.infractions.append(Infraction(
                    YIELD_EMERGENCY, t, _ego_xy(world), (i,),
                    f"emergency vehicle {i} kept behind for {t - t0:.1f} s"))


class ScenarioTimeoutCriterion(Criterion):
    """One infraction for each scenario whose `timed_out` turns true."""

    def __init__(self, scenarios: Sequence[ScenarioLike]) -> None:
        super().__init__()
        self.scenarios = list(scenarios)
        self.done: set[int] = set()

    def update(self, world, events: Sequence) -> None:
        for k, sc in enumerate(self.scenarios):
            if k not in self.done and bool(getattr(sc, "timed_out", False)):
                self.done.add(k)
                name = getattr(sc, "name", type(sc).__name__)
                self.infractions.append(Infraction(
                    SCENARIO_TIMEOUT, float(world.t), _ego_xy(world), (),
                    f"scenario {k} ({name}) timed out"))


class BlockedCriterion(Criterion):
    """The ego below `blocked_speed_mps` for `blocked_s` s in a row."""

    def __init__(self, cfg: CriteriaConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.still_s = 0.0
        self.blocked = False

    def update(self, world, events: Sequence) -> None:
        self.still_s = self.still_s + world.dt if world.ego.speed < self.cfg.blocked_speed_mps \
            else 0.0
        if self.still_s >= self.cfg.blocked_s - 1e-9 and not self.blocked:
            self.blocked = True
            self.infractions.append(Infraction(
                VEHICLE_BLOCKED, float(world.t), _ego_xy(world), (),
                f"below {self.cfg.blocked_speed_mps} m/s for {self.still_s:.1f} s"))


@dataclass
class Criteria:
    """Every criterion of one route run. Build with `Criteria.build(world, route, ...)` right
    after `World.reset`, call `update(world, events)` after each step (returns the termination
    reason or ""), and `finish(world, reason)` once at the end."""

    cfg: CriteriaConfig
    progress: RouteProgress
    parts: list[Criterion]
    timeout_s: float
    extra: list[Infraction] = field(default_factory=list)

    @staticmethod
    def build(world, route: Route, scenarios: Sequence[ScenarioLike] = (),
              cfg: CriteriaConfig | None = None) -> Criteria:
        cfg = cfg or CriteriaConfig()
        progress = RouteProgress(world, route, cfg, scenarios)
        watchers: list[Criterion] = [
            CollisionCriterion(cfg), RedLightCriterion(world), StopSignCriterion(world, cfg),
            MinSpeedCriterion(progress, cfg), YieldEmergencyCriterion(cfg),
            ScenarioTimeoutCriterion(scenarios)] if cfg.infractions else []
        parts: list[Criterion] = [progress, *watchers, BlockedCriterion(cfg)]
        return Criteria(cfg, progress, parts, cfg.route_timeout_s(progress.length_m))

    def update(self, world, events: Sequence) -> str:
        for c in self.parts:
            c.update(world, events)
        if self.progress.completed(world):
            return COMPLETED
        if self.progress.deviated:
            return ROUTE_DEVIATION
        if any(isinstance(c, BlockedCriterion) and c.blocked for c in self.parts):
            return VEHICLE_BLOCKED
        if world.t >= self.timeout_s - 1e-9:
            self.extra.append(Infraction(ROUTE_TIMEOUT, float(world.t), _ego_xy(world), (),
                                         f"route timeout {self.timeout_s:.1f} s"))
            return ROUTE_TIMEOUT
        return ""

    def finish(self, world) -> None:
        for c in self.parts:
            c.finish(world)

    @property
    def infractions(self) -> list[Infraction]:
        """All infractions, in time order."""
        out = [x for c in self.parts for x in c.infractions] + self.extra
        return sorted(out, key=lambda x: x.t_s)
