"""Scenario types built on actor flows: unprotected turns across or into a flow, a bike flow,
highway merges and exits, interurban turns and an oncoming flow invading the ego's lane.

Every flow starts at the trigger and stops when the scenario ends or times out (240 s)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from scenarios.registry import Scenario, register
from scenarios.toolkit import (
    ActorFlow,
    approach,
    crossing_connector,
    entry_of,
    exit_of,
    interval,
    junction_connectors,
    next_connector,
    pin_offset,
    side_lane,
    upstream,
)
from sim.types import ActorKind, LaneKind, LightState, RoadOption

TURN_FLOW: dict[str, Any] = {"flow_speed": 20.0, "source_dist_interval": (25.0, 50.0),
                             "source_distance": 50.0}
ROAD_FLOW: dict[str, Any] = {"flow_speed": 10.0, "source_dist_interval": (20.0, 50.0),
                             "source_distance": 60.0}


class _Flows(Scenario):
    """Base of flow scenarios: `sources()` gives (lane path, s m, kind) per flow; the flows
    run from the trigger to the end. Flow speeds are capped by the lanes' limits."""

    TIMEOUT = True
    END_M = 120.0

    def sources(self, world) -> list[tuple[list[int], float, ActorKind]]:
        raise NotImplementedError

    def spawn(self, world) -> None:
        gap = interval(self.p("source_dist_interval"), "source_dist_interval")
        self.flows = [ActorFlow(path, s, float(self.p("flow_speed")), gap, self.rng, kind)
                      for path, s, kind in self.sources(world)]

    def start(self, world) -> None:
        self.update(world)

    def update(self, world) -> None:
        for f in self.flows:
            f.tick(world)

    def finish(self, world) -> None:
        for f in self.flows:
            f.active = False
        super().finish(world)


class _JunctionFlow(_Flows):
    """A flow through the first junction on the route after the trigger, on a movement that
    crosses the ego's (`oncoming` / `into_exit` select which); `signalized` types need a light
    and hold the ego's and the flow's lights green while running."""

    PARAMS: ClassVar[dict[str, Any]] = TURN_FLOW
    ego_turn: RoadOption | None = None
    flow_turn: RoadOption | None = RoadOption.STRAIGHT
    oncoming: bool | None = True
    into_exit = False
    kinds: tuple[int, ...] = (LaneKind.DRIVING,)
    signalized = False

    def flow_connectors(self, world) -> list[int]:
        c = crossing_connector(world.map, self.conn, self.flow_turn, self.kinds,
                               self.into_exit, self.oncoming)
        return [c] if c >= 0 else []

    def sources(self, world) -> list[tuple[list[int], float, ActorKind]]:
        lt = world.map.lanes
        _i, self.conn = next_connector(self.route, lt, self.trigger_index)
        if self.conn < 0:
            raise ValueError(f"scenario {self.name!r} ({self.TYPE}): no junction ahead")
        self.junction = int(lt.junction[self.conn])
        self.flow_conns = self.flow_connectors(world)
        if not self.flow_conns:
            raise ValueError(f"scenario {self.name!r} ({self.TYPE}): junction {self.junction} "
                             "has no movement for the flow")
        if self.signalized and lt.light[entry_of(lt, self.conn)] < 0:
            raise ValueError(f"scenario {self.name!r} ({self.TYPE}): junction {self.junction} "
                             "is not signalized")
        out = []
        for c in self.flow_conns:
            e = entry_of(lt, c)
            hold = float(lt.length[e]) if np.isnan(lt.hold_s[e]) else float(lt.hold_s[e])
            path, s = approach(lt, e, hold, float(self.p("source_distance")),
                               [c, exit_of(lt, c)])
            kind = ActorKind.BICYCLE if lt.kind[c] == LaneKind.BIKE else ActorKind.VEHICLE
            out.append((path, s, kind))
        return out

    def _lights(self, world) -> list[int]:
        lt = world.map.lanes
        ids = [int(lt.light[entry_of(lt, c)]) for c in [self.conn, *self.flow_conns]]
        return [x for x in ids if x >= 0]

    def start(self, world) -> None:
        if self.signalized:
            world.signals.force(self._lights(world), LightState.GREEN)
        super().start(world)

    def finish(self, world) -> None:
        if self.signalized and self.triggered:
            world.signals.force(self._lights(world), -1)
        super().finish(world)


@register("SignalizedJunctionLeftTurn")
class SignalizedJunctionLeftTurn(_JunctionFlow):
    """Unprotected left turn at a signalized junction across an oncoming flow (the ego's and
    the flow's lights held green). Parameters: flow_speed (20 m/s), source_dist_interval
    ((25, 50) m), source_distance (50 m before the flow's stop line), timeout_s (240 s)."""

    signalized = True


@register("NonSignalizedJunctionLeftTurn")
class NonSignalizedJunctionLeftTurn(_JunctionFlow):
    """Unprotected left turn at an unsignalized junction across an oncoming flow. Parameters as
    SignalizedJunctionLeftTurn."""


@register("SignalizedJunctionRightTurn")
class SignalizedJunctionRightTurn(_JunctionFlow):
    """Right turn at a signalized junction merging into a flow from the left that drives into
    the ego's exit lane. Approximation: both lights are held green (the flow obeys no red);
    the traffic model's junction grants decide who goes first. Parameters as the left turn."""

    oncoming = None
    into_exit = True
    signalized = True


@register("NonSignalizedJunctionRightTurn")
class NonSignalizedJunctionRightTurn(_JunctionFlow):
    """Right turn at an unsignalized junction into a flow from the left. Parameters as the left
    turn."""

    oncoming = None
    into_exit = True


@register("CrossingBicycleFlow")
class CrossingBicycleFlow(_JunctionFlow):
    """A flow of cyclists on a bike lane crosses the ego's turn. Parameters: flow_speed
    (10 m/s; bike lanes' limits cap it), source_dist_interval ((20, 50) m), source_distance
    (40 m), timeout_s (240 s). Falls back to any bike connector of the junction when none
    conflicts with the ego's movement."""

    PARAMS: ClassVar[dict[str, Any]] = {"flow_speed": 10.0,
                                        "source_dist_interval": (20.0, 50.0),
                                        "source_distance": 40.0}
    kinds = (LaneKind.BIKE,)
    oncoming = None
    flow_turn = None

    def flow_connectors(self, world) -> list[int]:
        got = super().flow_connectors(world)
        if got:
            return got
        bikes = junction_connectors(world.map, self.conn, self.kinds)
        return bikes[:1]


@register("InterurbanActorFlow")
class InterurbanActorFlow(_JunctionFlow):
    """Left turn off an interurban road across the oncoming flow. Parameters: flow_speed
    (10 m/s), source_dist_interval ((20, 50) m), source_distance (60 m), timeout_s (240 s)."""

    PARAMS: ClassVar[dict[str, Any]] = ROAD_FLOW


@register("InterurbanAdvancedActorFlow")
class InterurbanAdvancedActorFlow(_JunctionFlow):
    """Left turn onto an interurban road: the ego crosses one flow and merges into the other
    (two flows: one across the ego's path, one into its exit lane). Parameters as
    InterurbanActorFlow."""

    PARAMS: ClassVar[dict[str, Any]] = ROAD_FLOW

    def flow_connectors(self, world) -> list[int]:
        m = world.map
        a = crossing_connector(m, self.conn, RoadOption.STRAIGHT, self.kinds, False, None)
        b = crossing_connector(m, self.conn, RoadOption.STRAIGHT, self.kinds, True, None)
        return [c for c in (a, b) if c >= 0]


class _LaneFlow(_Flows):
    """Flows on the lanes the route changes into after the trigger (merging off an on-ramp's
    acceleration lane, changing towards an exit), starting `source_distance` m behind the
    change point so that the flow passes the ego; without a change on the route, the lane on
    the left. `all_lanes` puts a flow on every same-direction lane of the target road."""

    PARAMS: ClassVar[dict[str, Any]] = ROAD_FLOW
    all_lanes = False
    END_M = 250.0

    def sources(self, world) -> list[tuple[list[int], float, ActorKind]]:
        lt = world.map.lanes
        opts = self.route.options
        i0 = self.trigger_index
        i1 = self.route_index_at(self.trigger_arc + self.END_M)
        change = np.flatnonzero(np.isin(opts[i0:i1], (RoadOption.CHANGELANELEFT,
                                                       RoadOption.CHANGELANERIGHT)))
        targets: list[tuple[int, float]] = []
        if len(change):
            k = i0 + int(change[-1]) + 1
            targets.append((int(self.route.lanes[k]), float(self.route.s[k])))
        else:
            left = side_lane(world.map, self.trigger_lane, "left")
            if left < 0:
                raise ValueError(f"scenario {self.name!r} ({self.TYPE}): no lane to merge "
                                 "into after the trigger point")
            targets.append((left, self.trigger_s))
        if self.all_lanes:
            lane, s = targets[0]
            for side in ("left", "right"):
                nb = side_lane(world.map, lane, side)
                while nb >= 0:
                    targets.append((nb, s))
                    nb = side_lane(world.map, nb, side)
        out = []
        for lane, s in targets:
            path, s0 = upstream(lt, lane, s, float(self.p("source_distance")))
            out.append((path[:3], s0, ActorKind.VEHICLE))
        return out


@register("EnterActorFlow")
class EnterActorFlow(_LaneFlow):
    """Highway on-ramp merge into a flow on the lane the ego merges into. Parameters:
    flow_speed (10 m/s), source_dist_interval ((20, 50) m), source_distance (60 m behind the
    merge point), timeout_s (240 s)."""


@register("EnterActorFlowV2")
class EnterActorFlowV2(_LaneFlow):
    """EnterActorFlow with flows on every lane of the road merged into (approximation of the
    V2 layout, where the merge crosses the whole road). Parameters as EnterActorFlow."""

    all_lanes = True


@register("MergerIntoSlowTraffic")
class MergerIntoSlowTraffic(_LaneFlow):
    """Merge into slow dense traffic on the target lane. Parameters: flow_speed (5 m/s),
    source_dist_interval ((15, 30) m), source_distance (60 m), timeout_s (240 s)."""

    PARAMS: ClassVar[dict[str, Any]] = {"flow_speed": 5.0, "source_dist_interval": (15.0, 30.0),
                                        "source_distance": 60.0}


@register("MergerIntoSlowTrafficV2")
class MergerIntoSlowTrafficV2(_LaneFlow):
    """MergerIntoSlowTraffic with slow flows on every lane of the target road. Parameters as
    MergerIntoSlowTraffic."""

    PARAMS: ClassVar[dict[str, Any]] = MergerIntoSlowTraffic.PARAMS
    all_lanes = True


@register("HighwayExit")
class HighwayExit(_LaneFlow):
    """The ego crosses a flow on the kerb lane to take an exit: a flow on the lane the route
    changes into before the off-ramp. Parameters as EnterActorFlow."""


@register("InvadingTurn")
class InvadingTurn(_Flows):
    """An oncoming flow on the lane left of the ego's cuts into the ego's lane (its left body
    edge `offset` lane widths over the centre line); the ego must shift within its lane.

    Parameters: distance (100 m ahead of the trigger: where the oncoming flow starts), offset
    (0.25 lane widths), flow_speed (10 m/s), source_dist_interval ((20, 50) m), timeout_s
    (240 s). Approximation: the offset is re-pinned every step against traffic's lane-change
    slide (which pulls it 5 cm back per step), on any road, not only on bends.
    """

    PARAMS: ClassVar[dict[str, Any]] = {"distance": 100.0, "offset": 0.25, "flow_speed": 10.0,
                                        "source_dist_interval": (20.0, 50.0)}

    def sources(self, world) -> list[tuple[list[int], float, ActorKind]]:
        m, lt = world.map, world.map.lanes
        i = self.route_index_at(self.trigger_arc + float(self.p("distance")))
        lane, s = int(self.route.lanes[i]), float(self.route.s[i])
        xy, h = lt.pose(np.array([lane]), np.array([s]), np.array([-float(lt.width[lane])]))
        on, s_on, _d = m.project(xy[0], float(h[0]) + np.pi)
        if on < 0 or on == lane:
            raise ValueError(f"scenario {self.name!r} (InvadingTurn): no oncoming lane beside "
                             f"lane {lane}")
        self.oncoming = on
        w = float(lt.width[on])
        self.d_pin = -((w - 1.9) / 2 + float(self.p("offset")) * w)
        return [([on], s_on, ActorKind.VEHICLE)]

    def update(self, world) -> None:
        super().update(world)
        for f in self.flows:
            for aid in f.ids:
                pin_offset(world.traffic, aid, self.d_pin)


__all__ = ["CrossingBicycleFlow", "EnterActorFlow", "EnterActorFlowV2", "HighwayExit",
           "InterurbanActorFlow", "InterurbanAdvancedActorFlow", "InvadingTurn",
           "MergerIntoSlowTraffic", "MergerIntoSlowTrafficV2", "NonSignalizedJunctionLeftTurn",
           "NonSignalizedJunctionRightTurn", "SignalizedJunctionLeftTurn",
           "SignalizedJunctionRightTurn"]
