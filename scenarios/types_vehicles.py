"""Scenario types around single vehicles on the ego's road: parking exit, cut-ins, hard braking,
control loss and an emergency vehicle from behind."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from scenarios.registry import Scenario, register
from scenarios.toolkit import (
    TRAFFIC_LAT_MPS,
    ActorFlow,
    brake_to,
    lane_offset,
    place_on_route,
    road_traffic_ahead,
    row_of,
    side_lane,
    standing,
    successor_path,
    upstream,
)
from sim.map import PropKind
from sim.types import ActorKind, LaneKind, Role

SPOT_BEHIND_M = 5.0  # map parked cars kept this far behind the ego's spot (m)
SPOT_AHEAD_M = 11.0  # and this far ahead: room to pull out (m)
SPOT_MAX_M = 15.0  # the ego's spot at most this far from the trigger point (m)


@register("ParkingExit")
class ParkingExit(Scenario):
    """The ego starts in a parking spot between two parked cars and merges into traffic.

    Parameters: direction ('right' / 'left' parking side), front_vehicle_distance (20 m) and
    behind_vehicle_distance (10 m) of the parked cars from the ego, flow_distance (25 m): gap of
    the traffic flow on the ego's target lane, which starts 40 m behind the ego at flow_speed
    (10 m/s).
    Approximation: the flow uses a fixed gap `flow_distance` +-20 % (CARLA's background
    activity). The parking spot is the nearest parking lane on `direction`'s side. As the
    leaderboard's, the off-route criterion is off until the scenario ends (the ego has left
    the spot and driven `END_M` past the trigger).
    """

    PARAMS: ClassVar[dict[str, Any]] = {
        "direction": "right", "front_vehicle_distance": 20.0, "behind_vehicle_distance": 10.0,
        "flow_distance": 25.0, "flow_speed": 10.0}
    END_M = 40.0

    def parking_spot(self, world_map) -> tuple[int, float]:
        """The ego's spot (parking lane, arc length m) beside the located trigger point; a
        ValueError says why there is none (the route generator asks before it places the
        scenario, the runner leaves it out)."""
        lt = world_map.lanes
        lane = side_lane(world_map, self.trigger_lane, self.p("direction"), (LaneKind.PARKING,))
        if lane < 0:
            raise ValueError(f"scenario {self.name!r} (ParkingExit): no parking lane on the "
                             f"{self.p('direction')} of lane {self.trigger_lane}")
        s = self.trigger_s * lt.length[lane] / max(lt.length[self.trigger_lane], 1e-9)
        spot = self._free_spot(world_map, lane, float(s))
        off = math.inf if spot is None else float(np.hypot(*(
            lt.pose(np.array([lane]), np.array([spot]))[0][0]
            - self.route.points[self.trigger_index])))
        if off > SPOT_MAX_M:  # the route starts beside the ego, as the leaderboard's
            raise ValueError(f"scenario {self.name!r} (ParkingExit): no free parking spot on "
                             f"lane {lane} within {SPOT_MAX_M:.0f} m of the trigger point")
        return lane, spot

    @staticmethod
    def _free_spot(world_map, lane: int, s: float) -> float | None:
        """The arc length nearest `s` on the parking lane with none of the map's own parked cars
        from SPOT_BEHIND_M behind to SPOT_AHEAD_M ahead (room to pull out); None when there is
        no such spot (the ego would start inside a parked car)."""
        lt, props = world_map.lanes, world_map.props
        cars = props.center[props.kind == PropKind.PARKED_CAR]
        pts = lt.polyline(lane)
        d = np.hypot(*(cars[:, None] - pts[None]).transpose(2, 0, 1))  # (cars, points)
        on_lane = d.min(axis=1) < lt.width[lane]
        car_s = np.argmin(d, axis=1)[on_lane] * lt.spacing[lane]
        cand = np.arange(3.0, float(lt.length[lane]) - 3.0, 0.5)
        rel = car_s[None] - cand[:, None]
        ok = np.flatnonzero(~((rel > -SPOT_BEHIND_M) & (rel < SPOT_AHEAD_M)).any(axis=1))
        if len(ok) == 0:
            return None
        return float(cand[ok[np.argmin(np.abs(cand[ok] - s))]])

    @property
    def suspends_off_route(self) -> bool:
        return not self.finished

    def start_pose(self, world, route) -> tuple[np.ndarray, float]:
        """The parking spot beside the trigger point."""
        self.locate(route)
        lane, s = self.parking_spot(world.map)
        xy, h = world.map.lanes.pose(np.array([lane]), np.array([s]))
        return xy[0], float(h[0])

    def spawn(self, world) -> None:
        lt = world.map.lanes
        lane, s = self.parking_spot(world.map)
        for ds in (self.p("front_vehicle_distance"), -self.p("behind_vehicle_distance")):
            xy, h = lt.pose(np.array([lane]), np.array([s + ds]))
            self.actors.append(standing(world, ActorKind.VEHICLE, xy[0], float(h[0])))
        path, s0 = upstream(lt, self.trigger_lane, self.trigger_s, 40.0)
        gap = float(self.p("flow_distance"))
        self.flow = ActorFlow(path, s0, float(self.p("flow_speed")),
                              (0.8 * gap, 1.2 * gap), self.rng)

    def start(self, world) -> None:
        self.flow.tick(world)

    def update(self, world) -> None:
        self.flow.tick(world)

    def finish(self, world) -> None:
        self.flow.active = False
        super().finish(world)


class _CutIn(Scenario):
    """Shared cut-in machinery: a traffic actor placed on the ego's lane at a lateral offset
    (that of the lane it comes from) that it slides out of at traffic's lane-change speed
    (1 m/s), ahead of the ego, once the ego is `trigger_gap` m behind its spot."""

    END_M = 120.0
    cut_arc: float
    cut_id: int = -1
    cut_t: float | None = None

    def cut(self, world, from_lane: int, v: float, v_des: float | None = None) -> None:
        i = self.route_index_at(self.cut_arc)
        lane, s = int(self.route.lanes[i]), float(self.route.s[i])
        d = lane_offset(world.map.lanes, lane, s, from_lane) if from_lane >= 0 else 3.5
        self.cut_id = place_on_route(world, self.route, i, v, v_des=v_des, d=d)
        self.actors.append(self.cut_id)
        self.cut_t = float(world.t)
        self.cut_window_s = abs(d) / TRAFFIC_LAT_MPS + 1.0


@register("ParkingCutIn")
class ParkingCutIn(_CutIn):
    """A car parked on the parking lane ahead pulls out and cuts in front of the ego.

    Parameters: direction ('right'), distance (35 m from the trigger to the parked car),
    blocker_distance (28 m: a second parked car before it), speed (13 m/s, about 47 km/h; the
    lane's limit caps it), activation_m (20 m: it pulls out when the ego is this close).
    """

    PARAMS: ClassVar[dict[str, Any]] = {
        "direction": "right", "distance": 35.0, "blocker_distance": 28.0, "speed": 13.0,
        "activation_m": 20.0}

    def spawn(self, world) -> None:
        lt = world.map.lanes
        self.cut_arc = self.trigger_arc + float(self.p("distance"))
        self.park_lane = side_lane(world.map, self.trigger_lane, self.p("direction"),
                                   (LaneKind.PARKING, LaneKind.DRIVING))
        self.parked: dict[str, int] = {}
        for key, dist in (("blocker", self.p("blocker_distance")), ("car", self.p("distance"))):
            i = self.route_index_at(self.trigger_arc + float(dist))
            lane, s = int(self.route.lanes[i]), float(self.route.s[i])
            d = lane_offset(lt, lane, s, self.park_lane) if self.park_lane >= 0 else 3.5
            xy, h = lt.pose(np.array([lane]), np.array([s]), np.array([d]))
            self.parked[key] = standing(world, ActorKind.VEHICLE, xy[0], float(h[0]))
            self.actors.append(self.parked[key])

    def update(self, world) -> None:
        if self.cut_id < 0 and self.ego_arc >= self.cut_arc - float(self.p("activation_m")):
            world.scripted.remove([self.parked["car"]])
            self.cut(world, self.park_lane, 2.0, float(self.p("speed")))


@register("StaticCutIn")
class StaticCutIn(_CutIn):
    """A car from a queue stopped on the side lane cuts in front of the ego.

    Parameters: direction ('right'), distance (100 m from the trigger to the cutting car),
    queue (2 stopped cars ahead of it, 8 m apart), speed (the cut-in speed, 6 m/s),
    activation_m (25 m). Approximation: the queue stands (scripted) rather than being stopped
    traffic.
    """

    PARAMS: ClassVar[dict[str, Any]] = {
        "direction": "right", "distance": 100.0, "queue": 2, "speed": 6.0, "activation_m": 25.0}

    def spawn(self, world) -> None:
        lt = world.map.lanes
        self.cut_arc = self.trigger_arc + float(self.p("distance"))
        self.side = side_lane(world.map, self.trigger_lane, self.p("direction"),
                              (LaneKind.DRIVING, LaneKind.PARKING))
        self.parked: dict[str, int] = {}
        for k in range(int(self.p("queue")) + 1):
            i = self.route_index_at(self.cut_arc + 8.0 * k)
            lane, s = int(self.route.lanes[i]), float(self.route.s[i])
            d = lane_offset(lt, lane, s, self.side) if self.side >= 0 else 3.5
            xy, h = lt.pose(np.array([lane]), np.array([s]), np.array([d]))
            self.parked[str(k)] = standing(world, ActorKind.VEHICLE, xy[0], float(h[0]))
            self.actors.append(self.parked[str(k)])

    def update(self, world) -> None:
        if self.cut_id < 0 and self.ego_arc >= self.cut_arc - float(self.p("activation_m")):
            world.scripted.remove([self.parked["0"]])
            self.cut(world, self.side, float(self.p("speed")), float(self.p("speed")))


@register("HighwayCutIn")
class HighwayCutIn(_CutIn):
    """A car from the on-ramp side merges in front of the ego at a share of its speed.

    Parameters: direction ('right': the side it comes from), speed_ratio (0.8 of the ego's
    speed), ahead_m (15 m ahead of the ego when it starts). Approximation: instead of being
    synchronised along the on-ramp, the car appears on the side lane's line `ahead_m` in front
    of the ego at the trigger and slides in at 1 m/s.
    """

    PARAMS: ClassVar[dict[str, Any]] = {
        "direction": "right", "speed_ratio": 0.8, "ahead_m": 15.0}

    def start(self, world) -> None:
        self.cut_arc = self.ego_arc + float(self.p("ahead_m"))
        side = side_lane(world.map, self.trigger_lane, self.p("direction"))
        v = float(self.p("speed_ratio")) * max(world.ego.speed, 5.0)
        self.cut(world, side, v, v)


@register("HardBreakRoute")
class HardBreakRoute(Scenario):
    """The vehicles ahead of the ego brake hard to a stop, stand, then drive on.

    As the leaderboard's (StopFrontVehicles, Idle(10 s), StartFrontVehicles of its background
    activity): at the trigger a lead car is placed `distance` (20 m) ahead of the ego on its
    lane (the background activity always keeps vehicles there), driving at `speed` (default
    None: the lane's speed limit, which the background activity's front vehicles drive at);
    `brake_after_s` (2 s) later every background vehicle ahead of the ego on the driving lanes
    of its road (`road_traffic_ahead`) within the background activity's road radius
    (`BA_RADIUS_M` + `BA_RADIUS_S` x the ego's speed, m) brakes at `decel_mps2` (6 m/s^2) to a
    stop and stands until `stop_duration_s` (10 s) after that brake command; then they all
    drive on. The lead is background traffic too (role 0: the min-speed criterion counts it)
    and drives on with a desired speed drawn as traffic draws its own
    (`TrafficConfig.speed_factor` times its lane's limit).
    """

    PARAMS: ClassVar[dict[str, Any]] = {
        "distance": 20.0, "speed": None, "brake_after_s": 2.0, "decel_mps2": 6.0,
        "stop_duration_s": 10.0}
    END_M = 150.0
    BA_RADIUS_M = 45.0  # the background activity's base road radius: (2 + 1) vehicles x 15 m
    BA_RADIUS_S = 1.7  # its growth per m/s of the ego's speed (s)

    def start(self, world) -> None:
        i = self.route_index_at(self.ego_arc + float(self.p("distance")))
        speed = self.p("speed")
        v = float(world.map.lanes.speed_limit[self.route.lanes[i]]) if speed is None else float(
            speed)
        self.lead = place_on_route(world, self.route, i, v, v_des=v, role=Role.BACKGROUND)
        self.actors.append(self.lead)
        # actor id -> (arc length m, lane) where it came to a stop (None while braking)
        self.stopping: dict[int, tuple[float, int] | None] | None = None
        self.released = False

    def update(self, world) -> None:
        tr, t = world.traffic, world.t - self.t_trigger
        t_brake = float(self.p("brake_after_s"))
        if t < t_brake or self.released:
            return
        if self.stopping is None:
            radius = self.BA_RADIUS_M + self.BA_RADIUS_S * float(world.ego.speed)
            last = self.route_index_at(self.ego_arc + radius)
            ids = road_traffic_ahead(world, self.route, self.ego_index, last, radius)
            self.stopping = dict.fromkeys(sorted({self.lead, *ids}))
        if t - t_brake >= float(self.p("stop_duration_s")):
            self._release(world)
            return
        decel = float(self.p("decel_mps2"))
        for aid, pin in self.stopping.items():
            r = row_of(tr, aid)
            if r < 0:
                continue
            if pin is None:
                if brake_to(tr, aid, 0.0, decel, world.dt) <= 0.0:
                    self.stopping[aid] = (float(tr.s[r]), int(tr.lane[r]))
            else:
                tr.override(aid, v=0.0, s=pin[0] if int(tr.lane[r]) == pin[1] else None)

    def finish(self, world) -> None:
        self._release(world)
        super().finish(world)

    def _release(self, world) -> None:
        """Let the stopped vehicles drive on (once): the others keep their own desired speeds,
        the lead gets a background one."""
        if self.released:
            return
        self.released = True
        tr = world.traffic
        r = row_of(tr, self.lead)
        if r >= 0:
            factor = self.rng.uniform(*tr.cfg.speed_factor)
            tr.set_desired_speed(self.lead,
                                 factor * float(world.map.lanes.speed_limit[tr.lane[r]]))


@register("ControlLoss")
class ControlLoss(Scenario):
    """Loss of control over debris: noise on the ego's throttle and steering over three spots.

    Parameters: distances ((15, 30, 45) m past the trigger: the debris spots), spot_m (5 m of
    road each), throttle_noise (0.03), steer_noise (0.055): each step on a spot the runner adds
    d_throttle = +-throttle_noise and d_steer = +-steer_noise with a random sign per spot.
    Approximation: the debris itself is not spawned (no small-prop machinery in the world).
    """

    PARAMS: ClassVar[dict[str, Any]] = {
        "distances": (15.0, 30.0, 45.0), "spot_m": 5.0, "throttle_noise": 0.03,
        "steer_noise": 0.055}
    END_M = 60.0

    def start(self, world) -> None:
        self.spots = [self.trigger_arc + float(x) for x in self.p("distances")]
        self.signs = self.rng.choice([-1.0, 1.0], size=(len(self.spots), 2))

    def control_noise(self, rng: np.random.Generator) -> tuple[float, float]:
        if not self.triggered or self.finished:
            return 0.0, 0.0
        for k, a in enumerate(self.spots):
            if a <= self.ego_arc < a + float(self.p("spot_m")):
                jitter = rng.uniform(0.5, 1.0, 2)
                return (float(self.signs[k, 0] * jitter[0] * self.p("throttle_noise")),
                        float(self.signs[k, 1] * jitter[1] * self.p("steer_noise")))
        return 0.0, 0.0


@register("YieldToEmergencyVehicle")
class YieldToEmergencyVehicle(Scenario):
    """An emergency vehicle (role 2) approaches from behind on the ego's lane; the ego should
    change lanes to let it pass.

    Parameters: distance (140 m behind the ego at the trigger), speed_ratio (1.3 of the lane's
    limit desired; traffic caps it at the limit, so it closes in on an ego below the limit).
    Approximation: it is lane-following traffic (it follows the ego's lane and may overtake by
    traffic's own lane changes); CARLA's ignores the rules of the road.
    """

    PARAMS: ClassVar[dict[str, Any]] = {
        "distance": 140.0, "speed_ratio": 1.3}
    END_M = 300.0
    TIMEOUT = True

    def start(self, world) -> None:
        lt = world.map.lanes
        lane, s = (world.ego_lane, world.ego_s) if world.ego_lane >= 0 else (
            self.trigger_lane, self.trigger_s)
        path, s0 = upstream(lt, lane, s, float(self.p("distance")))
        ahead = [int(x) for x in self.route.lanes[self.ego_index: self.ego_index + 400]]
        path = successor_path(lt, path + ahead)
        limit = float(lt.speed_limit[lane])
        self.ev = world.traffic.place(path, s0, limit, v_des=float(
            self.p("speed_ratio")) * limit, role=Role.EMERGENCY, length=5.5, width=2.1)
        self.actors.append(self.ev)


__all__ = ["ControlLoss", "HardBreakRoute", "HighwayCutIn", "ParkingCutIn", "ParkingExit",
           "StaticCutIn", "YieldToEmergencyVehicle"]
