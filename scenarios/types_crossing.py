"""Scenario types where something crosses the ego's path: pedestrians and cyclists stepping out,
crossings after a turn, red-light runners, a blocked junction exit and a light held green."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from scenarios.registry import Scenario, register
from scenarios.toolkit import (
    approach,
    crossing_connector,
    entry_of,
    exit_of,
    junction_lights,
    lane_offset,
    next_connector,
    retire_arrived,
    side_lane,
    standing,
)
from sim.types import ActorKind, JunctionControl, LaneKind, LightState, RoadOption, Role

KMH = 1 / 3.6


class _StepOut(Scenario):
    """A walker (or cyclist) waits hidden beside the ego's lane `distance` m past the trigger
    and, at the trigger, walks straight across the ego's lane to 1 m past its far edge, where
    it leaves the world (`retire_arrived`)."""

    PARAMS: ClassVar[dict[str, Any]] = {}
    END_M = 40.0
    hide_offset_m = 2.5  # from the lane edge, m

    def crossing_kind(self) -> ActorKind:
        return ActorKind.PEDESTRIAN

    def spawn(self, world) -> None:
        lt = world.map.lanes
        side = 1.0 if self.p("direction") == "right" else -1.0
        i = self.route_index_at(self.trigger_arc + float(self.p("distance")))
        lane, s = int(self.route.lanes[i]), float(self.route.s[i])
        self.cross_lane, self.cross_s = lane, s
        half = float(lt.width[lane]) / 2
        start_d = side * (self.edge_m(world, lane, s) + self.hide_offset_m)
        end_d = -side * (half + 1.0)
        (self.start_xy, self.end_xy), _h = lt.pose(np.array([lane, lane]), np.array([s, s]),
                                                  np.array([start_d, end_d]))
        # the blocker: just before the walker as seen from the ego, between it and the lane
        bd = side * (self.edge_m(world, lane, s) + self.hide_offset_m - 0.3)
        bxy, bh = lt.pose(np.array([lane]), np.array([s - self.blocker_back_m()]),
                          np.array([bd]))
        self.blocker = self.make_blocker(world, bxy[0], float(bh[0]))
        self.actors.append(self.blocker)
        self.walker = -1
        self.crossing: dict[int, np.ndarray] = {}

    def edge_m(self, world, lane: int, s: float) -> float:
        """Distance (m) from the lane centre to where the walker hides."""
        return float(world.map.lanes.width[lane]) / 2

    def blocker_back_m(self) -> float:
        return 1.2

    def make_blocker(self, world, xy: np.ndarray, heading: float) -> int:
        return standing(world, ActorKind.STATIC, xy, heading, (0.9, 0.9, 1.8))

    def start(self, world) -> None:
        self.walker = world.script_crossing(self.crossing_kind(), self.start_xy, self.end_xy,
                                            float(self.p("speed")))
        self.actors.append(self.walker)
        self.crossing[self.walker] = self.end_xy

    def update(self, world) -> None:
        retire_arrived(world, self.crossing)


@register("DynamicObjectCrossing")
class DynamicObjectCrossing(_StepOut):
    """A pedestrian (or cyclist: blocker_model 'bicycle') steps out from behind a prop at the
    roadside and crosses the ego's lane.

    Parameters: distance (12 m past the trigger), direction ('right' side), speed (2 m/s),
    blocker_model ('pedestrian' / 'bicycle': what crosses), crossing_angle (0 deg; kept for the
    route files, the crossing is square to the lane).
    """

    PARAMS: ClassVar[dict[str, Any]] = {"distance": 12.0, "direction": "right", "speed": 2.0,
                                        "blocker_model": "pedestrian", "crossing_angle": 0.0}

    def crossing_kind(self) -> ActorKind:
        return ActorKind.BICYCLE if self.p("blocker_model") == "bicycle" else \
            ActorKind.PEDESTRIAN


@register("ParkingCrossingPedestrian")
class ParkingCrossingPedestrian(_StepOut):
    """A pedestrian steps out from behind a car parked at the kerb and crosses the ego's lane.

    Parameters: distance (12 m), direction ('right'), speed (2 m/s), crossing_angle (0 deg).
    The parked car stands on the parking lane when there is one, else at the lane edge.
    """

    PARAMS: ClassVar[dict[str, Any]] = {"distance": 12.0, "direction": "right", "speed": 2.0,
                                        "crossing_angle": 0.0}
    hide_offset_m = 1.0

    def edge_m(self, world, lane: int, s: float) -> float:
        lt = world.map.lanes
        park = side_lane(world.map, lane, self.p("direction"), (LaneKind.PARKING,))
        if park >= 0:
            return abs(lane_offset(lt, lane, s, park))
        return float(lt.width[lane]) / 2 + 1.2

    def blocker_back_m(self) -> float:
        return 3.0

    def make_blocker(self, world, xy: np.ndarray, heading: float) -> int:
        return standing(world, ActorKind.VEHICLE, xy, heading)


@register("PedestrianCrossing")
class PedestrianCrossing(Scenario):
    """A group of pedestrians crosses the first crosswalk on the route after the trigger.

    Parameters: count (3), speed ((1.3, 2.0) m/s interval, one draw each), delay_s (0.6 s
    between walkers). They start at the trigger from the kerb end on the ego's right and leave
    the world once across (`retire_arrived`).
    """

    PARAMS: ClassVar[dict[str, Any]] = {"count": 3, "speed": (1.3, 2.0), "delay_s": 0.6}
    END_M = 60.0

    def spawn(self, world) -> None:
        cw_of: dict[int, tuple[int, float]] = {}
        for cw in world.map.crosswalks:
            for lane, s0, _s1 in cw.lanes:
                cw_of.setdefault(int(lane), (cw.id, float(s0)))
        lanes, ss = self.route.lanes, self.route.s
        self.crosswalk = -1
        for i in range(self.trigger_index, len(lanes)):
            hit = cw_of.get(int(lanes[i]))
            if hit and ss[i] <= hit[1] + 1.0:
                self.crosswalk, self.cross_index = hit[0], i
                break
        if self.crosswalk < 0:
            raise ValueError(f"scenario {self.name!r} (PedestrianCrossing): no crosswalk on the "
                             "route after the trigger point")

    def start(self, world) -> None:
        cw = world.map.crosswalks[self.crosswalk]
        h = self.route.heading[self.cross_index]
        right = np.array([-np.sin(h), np.cos(h)])
        ends = cw.ends if (cw.ends[0] - cw.ends[1]) @ right > 0 else cw.ends[::-1]
        axis = (ends[1] - ends[0]) / max(np.linalg.norm(ends[1] - ends[0]), 1e-9)
        across = np.array([-axis[1], axis[0]])
        lo, hi = (float(x) for x in self.p("speed"))
        self.speeds = self.rng.uniform(lo, hi, int(self.p("count")))
        self.crossing: dict[int, np.ndarray] = {}
        for k, v in enumerate(self.speeds):
            off = across * 0.7 * (k - (len(self.speeds) - 1) / 2)
            aid = world.script_crossing(ActorKind.PEDESTRIAN, ends[0] + off, ends[1] + off,
                                        float(v), k * float(self.p("delay_s")))
            self.actors.append(aid)
            self.crossing[aid] = ends[1] + off

    def update(self, world) -> None:
        retire_arrived(world, self.crossing)


class _AfterTurn(Scenario):
    """Something crosses the ego's exit lane just after the junction when the ego enters the
    first connector on the route past the trigger, and leaves the world once across
    (`retire_arrived`)."""

    END_M = 80.0
    kind = ActorKind.BICYCLE

    def spawn(self, world) -> None:
        lt = world.map.lanes
        _i, conn = next_connector(self.route, lt, self.trigger_index)
        if conn < 0:
            raise ValueError(f"scenario {self.name!r} ({self.TYPE}): no junction on the route "
                             "after the trigger point")
        self.conn, self.exit = conn, exit_of(lt, conn)
        s = float(self.p("distance"))
        half = float(lt.width[self.exit]) / 2 + 2.0
        (a, b), _ = lt.pose(np.array([self.exit] * 2), np.array([s, s]),
                            np.array([half, -half]))
        self.start_xy, self.end_xy = a, b
        self.mover = -1
        self.crossing: dict[int, np.ndarray] = {}

    def update(self, world) -> None:
        if self.mover < 0 and world.ego_lane == self.conn:
            self.mover = world.script_crossing(self.kind, self.start_xy, self.end_xy,
                                               float(self.p("speed")))
            self.actors.append(self.mover)
            self.crossing[self.mover] = self.end_xy
        retire_arrived(world, self.crossing)


@register("VehicleTurningRoute")
class VehicleTurningRoute(_AfterTurn):
    """A cyclist crosses the ego's exit lane just after the ego turns at a junction.

    Parameters: distance (8 m into the exit lane), speed (4 m/s). It starts when the ego enters
    the junction."""

    PARAMS: ClassVar[dict[str, Any]] = {"distance": 8.0, "speed": 4.0}


@register("VehicleTurningRoutePedestrian")
class VehicleTurningRoutePedestrian(_AfterTurn):
    """A pedestrian crosses the ego's exit lane just after the ego turns at a junction.

    Parameters: distance (6 m into the exit lane), speed (2 m/s)."""

    PARAMS: ClassVar[dict[str, Any]] = {"distance": 6.0, "speed": 2.0}
    kind = ActorKind.PEDESTRIAN


LEAD_FACTOR = 0.7  # the runner reaches the junction in this share of the ego's time to it


class _Runner(Scenario):
    """An emergency vehicle (role 2) drives through the junction ahead across the ego's path
    at `speed` (capped by the lanes' limits, as all traffic) ignoring its light / stop sign (it
    holds the junction's grant from the start), timed to reach the junction when the ego
    does."""

    PARAMS: ClassVar[dict[str, Any]] = {"direction": "right", "speed": 60 * KMH}
    END_M = 100.0
    signalized = True

    def spawn(self, world) -> None:
        m = world.map
        lt = m.lanes
        i, conn = next_connector(self.route, lt, self.trigger_index)
        if conn < 0:
            raise ValueError(f"scenario {self.name!r} ({self.TYPE}): no junction ahead")
        self.conn_index, self.conn = i, conn
        self.junction = int(lt.junction[conn])
        ctrl = m.junctions[self.junction].control
        if self.signalized != (ctrl == JunctionControl.SIGNALIZED):
            kind = "signalized" if self.signalized else "unsignalized"
            raise ValueError(f"scenario {self.name!r} ({self.TYPE}): the junction ahead "
                             f"({self.junction}) is not {kind}")
        self.cross = crossing_connector(m, conn, RoadOption.STRAIGHT, oncoming=False)
        if self.cross < 0:
            raise ValueError(f"scenario {self.name!r} ({self.TYPE}): no crossing movement")
        self.runner = -1

    def start(self, world) -> None:
        lt, m = world.map.lanes, world.map
        entry = entry_of(lt, self.cross)
        if self.signalized:
            lights = junction_lights(m, self.junction)
            world.signals.force(lights, LightState.RED)
            mine = [int(x) for x in (lt.light[entry_of(lt, self.conn)],) if x >= 0]
            world.signals.force(mine, LightState.GREEN)
        # traffic keeps to the lanes' limits: time the arrival with the speed it will drive
        vmax = world.traffic.lane_vmax
        v = min(float(self.p("speed")), float(vmax[entry]), float(vmax[self.cross]))
        ego_left = max(float(self.arc[self.conn_index]) - self.ego_arc, 0.0)
        # a little before the ego at its current speed (it usually speeds up): the runner
        # must be the one in the junction first
        t_arrive = LEAD_FACTOR * ego_left / max(world.ego.speed, 5.0)
        hold = float(lt.hold_s[entry]) if not np.isnan(lt.hold_s[entry]) else float(
            lt.length[entry])
        path, s = approach(lt, entry, hold, v * t_arrive, [self.cross, exit_of(lt, self.cross)])
        self.runner = world.traffic.place(path, s, v, v_des=v, role=Role.EMERGENCY, granted=True,
                                          length=5.2, width=2.0)
        self.actors.append(self.runner)

    def finish(self, world) -> None:
        if self.signalized and self.triggered:
            world.signals.force(junction_lights(world.map, self.junction), -1)
        super().finish(world)


@register("OppositeVehicleRunningRedLight")
class OppositeVehicleRunningRedLight(_Runner):
    """An emergency vehicle runs the red light of the cross street at 60 km/h while the ego
    has green. Parameters: direction ('right'), speed (16.7 m/s). Traffic caps its speed at
    the lanes' limits (approximation)."""


@register("OppositeVehicleTakingPriority")
class OppositeVehicleTakingPriority(_Runner):
    """At an unsignalized junction a vehicle from the cross street takes priority and crosses
    at 60 km/h. Parameters: direction ('right'), speed (16.7 m/s)."""

    signalized = False


@register("BlockedIntersection")
class BlockedIntersection(Scenario):
    """A stopped car blocks the exit of the ego's turn, `blocker_distance` m past the junction
    (centre of the car at that arc length on the exit lane). Parameters: blocker_distance
    (5 m), block_time_s (10 s), block_near_m (15 m): the blocker appears when the scenario
    triggers; as the leaderboard's, once the ego has come within `block_near_m` of it, it stays
    `block_time_s` more and is removed (the ego must wait, not push through)."""

    PARAMS: ClassVar[dict[str, Any]] = {"blocker_distance": 5.0, "block_time_s": 10.0,
                                        "block_near_m": 15.0}
    END_M = 80.0
    TIMEOUT = True

    def spawn(self, world) -> None:
        lt = world.map.lanes
        _i, conn = next_connector(self.route, lt, self.trigger_index)
        if conn < 0:
            raise ValueError(f"scenario {self.name!r} (BlockedIntersection): no junction ahead")
        self.exit = exit_of(lt, conn)
        xy, h = lt.pose(np.array([self.exit]), np.array([float(self.p("blocker_distance"))]))
        self.blocker_xy, self.blocker_h = xy[0], float(h[0])
        self.blocker = -1
        self.t_near: float | None = None

    def start(self, world) -> None:
        """The blocker appears at the trigger (earlier, background traffic would queue behind
        it and hold the ego back before it ever reaches the junction)."""
        self.blocker = standing(world, ActorKind.VEHICLE, self.blocker_xy, self.blocker_h)
        self.actors.append(self.blocker)

    def update(self, world) -> None:
        if self.blocker < 0:
            return
        if self.t_near is None:
            if np.hypot(*(world.ego.xy - self.blocker_xy)) < float(self.p("block_near_m")):
                self.t_near = float(world.t)
        elif world.t - self.t_near >= float(self.p("block_time_s")):
            world.scripted.remove([self.blocker])
            self.blocker = -1


@register("PriorityAtJunction")
class PriorityAtJunction(Scenario):
    """Support scenario: the ego's light at the next signalized junction turns green (the
    others red) at the trigger and is released when the ego has left the junction."""

    PARAMS: ClassVar[dict[str, Any]] = {}
    END_M = 200.0

    def spawn(self, world) -> None:
        lt = world.map.lanes
        i = self.trigger_index
        self.junction, self.conn = -1, -1
        while True:
            i, conn = next_connector(self.route, lt, i)
            if conn < 0:
                break
            if lt.light[entry_of(lt, conn)] >= 0:
                self.junction, self.conn, self.conn_index = int(lt.junction[conn]), conn, i
                break
            while i < len(self.route) and lt.junction[self.route.lanes[i]] >= 0:
                i += 1
        if self.conn < 0:
            raise ValueError(f"scenario {self.name!r} (PriorityAtJunction): no signalized "
                             "junction ahead")
        self.left_junction = False

    def start(self, world) -> None:
        lt = world.map.lanes
        world.signals.force(junction_lights(world.map, self.junction), LightState.RED)
        world.signals.force([int(lt.light[entry_of(lt, self.conn)])], LightState.GREEN)

    def update(self, world) -> None:
        if self.ego_index > self.conn_index and world.map.lanes.junction[
                self.route.lanes[self.ego_index]] < 0:
            self.finish(world)

    def finish(self, world) -> None:
        if self.triggered and self.junction >= 0:
            world.signals.force(junction_lights(world.map, self.junction), -1)
        super().finish(world)


__all__ = ["BlockedIntersection", "DynamicObjectCrossing", "OppositeVehicleRunningRedLight",
           "OppositeVehicleTakingPriority", "ParkingCrossingPedestrian", "PedestrianCrossing",
           "PriorityAtJunction", "VehicleTurningRoute", "VehicleTurningRoutePedestrian"]
