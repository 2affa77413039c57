"""Tests for the scenario registry and the scenario types, each alone on a short route in a quiet
world (no background traffic), the ego driven by the plain route follower."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from scenarios.registry import (
    SCENARIOS,
    Scenario,
    load_types,
    make_scenario,
    recording_windows,
    register,
)
from scenarios.toolkit import row_of
from sim.follower import FollowerConfig, RouteFollower
from sim.route import Route, planner_for
from sim.types import JunctionControl, LaneKind, LightState, RoadOption
from sim.world import World
from tests.sim.helpers import quiet_world

LB2_TYPES = [
    "ParkingExit", "ParkingCutIn", "StaticCutIn", "HighwayCutIn", "HardBreakRoute",
    "ControlLoss", "DynamicObjectCrossing", "ParkingCrossingPedestrian", "PedestrianCrossing",
    "VehicleTurningRoute", "VehicleTurningRoutePedestrian", "OppositeVehicleRunningRedLight",
    "OppositeVehicleTakingPriority", "BlockedIntersection", "PriorityAtJunction",
    "SignalizedJunctionLeftTurn", "NonSignalizedJunctionLeftTurn",
    "SignalizedJunctionRightTurn", "NonSignalizedJunctionRightTurn", "CrossingBicycleFlow",
    "EnterActorFlow", "EnterActorFlowV2", "MergerIntoSlowTraffic", "MergerIntoSlowTrafficV2",
    "HighwayExit", "InterurbanActorFlow", "InterurbanAdvancedActorFlow", "InvadingTurn",
    "YieldToEmergencyVehicle",
]


# ---- scene helpers ----------------------------------------------------------------------------
def straight_route(w: World) -> Route:
    """A route from the start of a driving lane with a parking lane on its right, straight
    through the junction at its end and 60 m on (about 170 m)."""
    m, lt = w.map, w.map.lanes
    for road in m.roads:
        for group in road.groups:
            lane = group[0]
            if lt.kind[lane] != LaneKind.DRIVING or LaneKind.PARKING not in lt.kind[list(group)]:
                continue
            conn = [c for c in lt.successors[lane] if c >= 0 and lt.turn[c] == RoadOption.STRAIGHT]
            if not conn:
                continue
            ex = int(lt.successors[conn[0], 0])
            if lt.length[ex] < 65:
                continue
            return planner_for(m).plan_lanes((int(lane), 2.0), (ex, 60.0))
    raise AssertionError("no lane with a parking lane beside it")


def turn_routes(w: World, control: JunctionControl, turn: RoadOption, approach_m: float = 45.0
                ) -> list[tuple[Route, int]]:
    """Routes entering a junction of `control` and making `turn`, with their connectors."""
    m, lt = w.map, w.map.lanes
    out = []
    for j in m.junctions:
        if j.control != control:
            continue
        for c in j.connectors:
            if lt.kind[c] != LaneKind.DRIVING or lt.turn[c] != turn:
                continue
            e, x = int(lt.predecessors[c, 0]), int(lt.successors[c, 0])
            if lt.length[e] < approach_m + 5 or lt.length[x] < 35:
                continue
            r = planner_for(m).plan_lanes((e, float(lt.length[e]) - approach_m), (x, 30.0))
            out.append((r, int(c)))
    assert out, f"no {control.name} junction with a {turn.name} turn"
    return out


def turn_route(w: World, control: JunctionControl, turn: RoadOption) -> tuple[Route, int]:
    return turn_routes(w, control, turn)[0]


def fitting(w: World, name: str, control: JunctionControl, turn: RoadOption,
            params: dict | None = None) -> tuple[Scenario, Route]:
    """The first junction route on which scenario type `name` sets up."""
    for route, _c in turn_routes(w, control, turn):
        sc = make_scenario(name, "s", trigger_at(route, 2), params)
        w.reset(0, route.points[0], float(route.heading[0]))
        try:
            sc.setup(w, route)
        except ValueError:
            continue
        return make_scenario(name, "s", trigger_at(route, 2), params), route
    raise AssertionError(f"no junction fits {name}")


def trigger_at(route: Route, i: int = 5) -> tuple[float, float, float]:
    return float(route.points[i, 0]), float(route.points[i, 1]), float(route.heading[i])


def run(w: World, sc: Scenario, route: Route, steps: int, drive: bool = True,
        check: Callable[[World, int], None] | None = None, cruise: float = 10.0,
        ego_speed: float = 0.0) -> None:
    """Reset the ego at the route start (or the scenario's start pose), set up, then step."""
    pose = sc.start_pose(w, route)
    xy, h = pose if pose is not None else (route.points[0], float(route.heading[0]))
    w.reset(0, xy, h, ego_speed)
    sc.setup(w, route)
    f = RouteFollower(route, FollowerConfig(cruise_mps=cruise, keep_gap_m=4.0))
    for k in range(steps):
        thr, st, br = f.drive(w) if drive else (0.0, 0.0, 1.0)
        w.step(thr, st, br)
        sc.tick(w)
        if check is not None:
            check(w, k)


@pytest.fixture(scope="module")
def urban() -> World:
    return quiet_world("urban")


@pytest.fixture(scope="module")
def highway() -> World:
    return quiet_world("highway")


# ---- registry ---------------------------------------------------------------------------------
def test_all_29_types_registered_once() -> None:
    types = load_types()
    assert sorted(types) == sorted(LB2_TYPES)
    assert len(LB2_TYPES) == len(set(LB2_TYPES)) == 29
    for name, cls in types.items():
        assert name == cls.TYPE and cls.__doc__


def test_duplicate_registration_raises() -> None:
    load_types()
    with pytest.raises(ValueError, match="HardBreakRoute"):
        register("HardBreakRoute")(type("Again", (Scenario,), {}))
    assert SCENARIOS["HardBreakRoute"].__name__ == "HardBreakRoute"


def test_unknown_param_rejected_by_name_and_defaults_applied() -> None:
    with pytest.raises(ValueError, match="'bogus_param'"):
        make_scenario("StaticCutIn", "s1", (0, 0, 0), {"bogus_param": 1})
    with pytest.raises(ValueError, match="NoSuchType"):
        make_scenario("NoSuchType", "s1", (0, 0, 0))
    sc = make_scenario("StaticCutIn", "s1", (0, 0, 0), {"direction": "left"})
    assert sc.params["distance"] == 100.0 and sc.params["direction"] == "left"
    d = {n: SCENARIOS[n].defaults() for n in LB2_TYPES}
    assert d["ParkingExit"]["front_vehicle_distance"] == 20.0
    assert d["ParkingExit"]["behind_vehicle_distance"] == 10.0
    assert d["ParkingExit"]["flow_distance"] == 25.0
    assert d["HighwayCutIn"]["speed_ratio"] == 0.8
    assert d["DynamicObjectCrossing"]["distance"] == 12.0
    assert d["DynamicObjectCrossing"]["speed"] == 2.0
    assert d["PedestrianCrossing"]["count"] == 3
    assert tuple(d["PedestrianCrossing"]["speed"]) == (1.3, 2.0)
    assert d["OppositeVehicleRunningRedLight"]["speed"] == pytest.approx(60 / 3.6)
    assert d["BlockedIntersection"]["blocker_distance"] == 5.0
    for n in ("SignalizedJunctionLeftTurn", "NonSignalizedJunctionRightTurn"):
        assert d[n]["flow_speed"] == 20.0 and tuple(d[n]["source_dist_interval"]) == (25, 50)
        assert d[n]["timeout_s"] == 240.0
    assert d["CrossingBicycleFlow"]["flow_speed"] == 10.0
    assert tuple(d["EnterActorFlow"]["source_dist_interval"]) == (20, 50)
    assert d["InvadingTurn"]["offset"] == 0.25
    assert d["YieldToEmergencyVehicle"]["distance"] == 140.0
    assert d["ControlLoss"]["throttle_noise"] == 0.03
    assert d["ControlLoss"]["steer_noise"] == 0.055
    assert "timeout_s" not in d["DynamicObjectCrossing"]


def test_recording_windows() -> None:
    assert recording_windows([30.0, 5.0, 40.0], 55.0) == [(5.0, 25.0), (30.0, 40.0),
                                                         (40.0, 55.0)]
    assert recording_windows([], 10.0) == []


# ---- behaviours -------------------------------------------------------------------------------
def test_trigger_starts_within_5m(urban: World) -> None:
    route = straight_route(urban)
    sc = make_scenario("HardBreakRoute", "h", trigger_at(route, 40))
    seen: list[float] = []

    def check(w: World, k: int) -> None:
        if sc.triggered and not seen:
            seen.append(sc.ego_arc)

    run(urban, sc, route, 200, check=check)
    assert seen and 35.0 - 1.0 <= seen[0] <= 40.0


def test_hard_brake_lead_stops_for_the_duration_then_drives_on(urban: World) -> None:
    """The lead drives at its lane's limit (the default speed), stops, stands until
    `stop_duration_s` after the brake command (the leaderboard's Idle(10) after
    StopFrontVehicles), then drives on."""
    route = straight_route(urban)
    sc = make_scenario("HardBreakRoute", "h", trigger_at(route, 3), {"stop_duration_s": 4.0})
    speeds: list[tuple[float, float]] = []
    run(urban, sc, route, 180, check=lambda w, k: speeds.append(
        (w.t - sc.t_trigger, float(w.traffic.v[row_of(w.traffic, sc.lead)]))))
    limit = float(urban.map.lanes.speed_limit[route.lanes[sc.route_index_at(sc.trigger_arc)]])
    assert speeds[0][1] == pytest.approx(limit, abs=0.5)
    brake, end = float(sc.p("brake_after_s")), 2.0 + float(sc.p("stop_duration_s"))
    assert all(v == 0.0 for t, v in speeds if brake + 3.0 < t < end)
    assert max(v for t, v in speeds if t > end + 1.0) > 1.0, "the lead never drove on"


def test_cut_in_enters_ego_lane_ahead(urban: World) -> None:
    route = straight_route(urban)
    sc = make_scenario("ParkingCutIn", "p", trigger_at(route, 3), {"distance": 40.0,
                                                                   "blocker_distance": 33.0})
    done: list[float] = []

    def check(w: World, k: int) -> None:
        tr = w.traffic
        if sc.cut_id >= 0 and not done:
            r = row_of(tr, sc.cut_id)
            if tr.lane[r] == w.ego_lane and abs(tr.d[r]) < 0.3 and tr.s[r] > w.ego_s:
                done.append(w.t - sc.cut_t)

    run(urban, sc, route, 240, check=check)
    assert done and done[0] <= sc.cut_window_s


def test_pedestrian_steps_out_into_ego_lane(urban: World) -> None:
    route = straight_route(urban)
    sc = make_scenario("DynamicObjectCrossing", "d", trigger_at(route, 3))
    reached: list[bool] = []

    def check(w: World, k: int) -> None:
        wk = w.walkers
        row = np.flatnonzero(wk.id == sc.walker) if sc.walker >= 0 else []
        if len(row):
            lane, _s, d = w.map.project(wk.xy[row[0]], float(route.heading[0]))
            reached.append(lane == sc.cross_lane and abs(d) < 1.0)

    run(urban, sc, route, 100, drive=False, check=check)
    assert any(reached)
    # once across (1 m past the lane's far edge) the walker leaves the world
    assert sc.walker >= 0 and sc.walker not in urban.walkers.id and not sc.crossing


def test_red_light_runner_crosses_on_red(urban: World) -> None:
    sc, route = fitting(urban, "OppositeVehicleRunningRedLight", JunctionControl.SIGNALIZED,
                        RoadOption.STRAIGHT)
    on_red: list[bool] = []

    def check(w: World, k: int) -> None:
        tr = w.traffic
        r = row_of(tr, sc.runner) if sc.runner >= 0 else -1
        if r >= 0 and tr.lane[r] == sc.cross:
            lt = w.map.lanes
            light = lt.light[lt.predecessors[sc.cross, 0]]
            on_red.append(int(w.light_state[light]) == LightState.RED)

    run(urban, sc, route, 300, drive=False, check=check)
    assert on_red and all(on_red)
    assert int(urban.traffic.role[row_of(urban.traffic, sc.runner)]) == 2 or sc.runner not in \
        urban.traffic.id


def test_blocked_intersection_car_5m_past_turn(urban: World) -> None:
    route, conn = turn_route(urban, JunctionControl.PRIORITY, RoadOption.RIGHT)
    sc = make_scenario("BlockedIntersection", "b", trigger_at(route))
    run(urban, sc, route, 5, drive=False)
    lt = urban.map.lanes
    ex = int(lt.successors[conn, 0])
    xy = urban.scripted.xy[np.flatnonzero(urban.scripted.id == sc.blocker)[0]]
    lane, s, d = urban.map.project(xy)
    assert lane == ex and s == pytest.approx(5.0, abs=0.3) and abs(d) < 0.2


def test_blocked_intersection_blocker_leaves_after_the_ego_waits(urban: World) -> None:
    """The follower drives up and stops behind the blocker; block_time_s after the ego came
    near, the blocker is gone and the ego gets through."""
    route, _conn = turn_route(urban, JunctionControl.PRIORITY, RoadOption.RIGHT)
    sc = make_scenario("BlockedIntersection", "b", trigger_at(route), {"block_time_s": 4.0})
    seen: dict[str, float] = {}

    def check(w: World, _k: int) -> None:
        if sc.t_near is not None and "near" not in seen:
            seen["near"] = w.t
        if "near" in seen and "gone" not in seen and sc.blocker not in w.scripted.id:
            seen["gone"] = w.t

    run(urban, sc, route, 900, check=check)
    assert "near" in seen and "gone" in seen
    assert seen["gone"] - seen["near"] == pytest.approx(4.0, abs=0.1)


@pytest.mark.parametrize("name", ["NonSignalizedJunctionLeftTurn",
                                  "SignalizedJunctionRightTurn", "CrossingBicycleFlow"])
def test_junction_flows_gaps_within_interval(urban: World, name: str) -> None:
    turn = RoadOption.RIGHT if "Right" in name or "Bicycle" in name else RoadOption.LEFT
    ctrl = JunctionControl.SIGNALIZED if name.startswith("Signalized") or "Bicycle" in name \
        else JunctionControl.PRIORITY
    sc, route = fitting(urban, name, ctrl, turn)
    run(urban, sc, route, 600 if 'Bicycle' in name else 300, drive=False)
    lo, hi = sc.p("source_dist_interval")
    f = sc.flows[0]
    assert len(f.spawned) >= 3
    step = f.speed * urban.dt + 0.5
    for _aid, _t, gap in f.spawned[1:]:
        assert lo <= gap <= hi + step
    assert sc.timed_out is False


def test_emergency_vehicle_approaches_from_behind(highway: World) -> None:
    lt = highway.map.lanes
    lane = int(np.argmax(np.where(lt.junction < 0, lt.length, 0)))
    route = planner_for(highway.map).plan_lanes((lane, 200.0), (lane, 600.0))
    sc = make_scenario("YieldToEmergencyVehicle", "y", trigger_at(route, 2))
    gaps: list[float] = []

    def check(w: World, k: int) -> None:
        tr = w.traffic
        r = row_of(tr, sc.ev) if hasattr(sc, "ev") else -1
        if r >= 0:
            rel = w.ego.xy - tr.xy[r]
            h = tr.heading[r]
            gaps.append(float(rel[0] * np.cos(h) + rel[1] * np.sin(h)))

    run(highway, sc, route, 200, check=check, cruise=10.0)
    assert gaps[0] > 120.0 and gaps[-1] < gaps[0] - 50.0 and gaps[-1] > 0
    assert int(highway.traffic.role[row_of(highway.traffic, sc.ev)]) == 2


def test_control_loss_noise_within_bounds(urban: World) -> None:
    route = straight_route(urban)
    sc = make_scenario("ControlLoss", "c", trigger_at(route, 3))
    rng = np.random.default_rng(0)
    noise: list[tuple[float, float]] = []
    run(urban, sc, route, 160, check=lambda w, k: noise.append(sc.control_noise(rng)))
    arr = np.array(noise)
    assert np.abs(arr[:, 0]).max() <= 0.03 + 1e-12 and np.abs(arr[:, 1]).max() <= 0.055 + 1e-12
    assert (np.abs(arr[:, 1]) > 0).sum() > 5 and (arr == 0).all(axis=1).sum() > 5


def test_parking_exit_start_pose_between_parked_cars(urban: World) -> None:
    route = straight_route(urban)
    sc = make_scenario("ParkingExit", "p", trigger_at(route, 15))
    run(urban, sc, route, 60, drive=False)
    lt = urban.map.lanes
    lane, _s, _d = urban.map.project(urban.ego.xy, urban.ego.heading, kinds=(LaneKind.PARKING,))
    assert lt.kind[lane] == LaneKind.PARKING
    cars = [urban.scripted.xy[np.flatnonzero(urban.scripted.id == a)[0]] for a in sc.actors]
    dist = sorted(np.hypot(*(c - urban.ego.xy)) for c in cars)
    assert dist == pytest.approx([10.0, 20.0], abs=0.5)
    assert sc.triggered and len(sc.flow.spawned) >= 1


def _candidates() -> list[tuple[str, Route]]:
    """Routes to try a scenario type on: urban straight and junction routes, then random
    routes on the highway and rural maps."""
    w = quiet_world("urban")
    out = [("urban", straight_route(w))]
    for ctrl in (JunctionControl.SIGNALIZED, JunctionControl.PRIORITY):
        for turn in (RoadOption.LEFT, RoadOption.RIGHT, RoadOption.STRAIGHT):
            out += [("urban", r) for r, _c in turn_routes(w, ctrl, turn)[:4]]
    for m in ("highway", "rural"):
        wm = quiet_world(m)
        rng = np.random.default_rng(1)
        out += [(m, planner_for(wm.map).random_route(rng, 250.0)) for _ in range(4)]
    return out


@pytest.mark.parametrize("name", LB2_TYPES)
def test_every_type_sets_up_triggers_and_runs(name: str) -> None:
    """Each type sets up on some short route, triggers when the ego arrives and runs 10 s."""
    for map_name, route in _candidates():
        w = quiet_world(map_name)
        sc = make_scenario(name, "s", trigger_at(route, 3))
        try:
            run(w, sc, route, 1, drive=False)
        except ValueError:
            continue
        sc = make_scenario(name, "s", trigger_at(route, 3))
        run(w, sc, route, 200)
        assert sc.triggered and sc.window() is not None
        assert sc.timed_out is False
        return
    raise AssertionError(f"{name}: no candidate route fits")


def test_parking_exit_without_a_free_spot_near_the_trigger_is_left_out(urban: World,
                                                                       capsys) -> None:
    """A parking lane full of parked cars: no spot to start from, so the scenario is left out
    (it used to start the ego inside a parked car, or tens of metres along the route) and the
    run starts at the route's first point."""
    from types import SimpleNamespace

    from scenarios.runner import FollowerDriver, run_route
    from scenarios.types_vehicles import ParkingExit
    from sim.map import PropKind

    route = straight_route(urban)
    sc = make_scenario("ParkingExit", "p", trigger_at(route, 15))
    sc.locate(route)
    lane, s = sc.parking_spot(urban.map)  # a free spot on the plain map
    lt = urban.map.lanes
    assert lt.kind[lane] == LaneKind.PARKING
    cars = lt.polyline(lane)[::5]  # a parked car every 5 m along the whole lane
    full = SimpleNamespace(lanes=lt, props=SimpleNamespace(
        center=cars, kind=np.full(len(cars), PropKind.PARKED_CAR)))
    assert ParkingExit._free_spot(full, lane, s) is None
    assert ParkingExit._free_spot(urban.map, lane, s) == s

    class Unplaceable(ParkingExit):
        @staticmethod
        def _free_spot(world_map, lane: int, s: float) -> float | None:
            return None

    res = run_route(urban.config, route, FollowerDriver(), 0,
                    scenarios=[Unplaceable("p", trigger_at(route, 15))], max_s=0.2)
    assert "ParkingExit): no free parking spot" in capsys.readouterr().err
    assert res.results["termination"] == "max_time" and res.ticks > 0


def test_a_route_looping_back_past_its_start_does_not_trigger_at_the_start(urban: World
                                                                            ) -> None:
    """The route's last leg passes right where the ego starts (2 m beside the first point, as
    a parked ego): the scenario 100 m on still waits for the ego to get there."""
    out = straight_route(urban)
    side = np.c_[-np.sin(out.heading), np.cos(out.heading)] * 2.0  # 2 m to the left
    back = Route(points=(out.points + side)[::-1], options=out.options[::-1],
                 lanes=out.lanes[::-1], s=out.s[::-1], heading=out.heading[::-1] + np.pi)
    loop = Route(points=np.concatenate([out.points, back.points]),
                 options=np.concatenate([out.options, back.options]),
                 lanes=np.concatenate([out.lanes, back.lanes]),
                 s=np.concatenate([out.s, back.s]),
                 heading=np.concatenate([out.heading, back.heading]))
    sc = make_scenario("HardBreakRoute", "h", trigger_at(loop, 100))
    urban.reset(0, loop.points[0] + side[0], float(loop.heading[0]))
    sc.setup(urban, loop)
    assert sc.ego_index < 5 and sc.ego_arc < 5.0
    for _ in range(10):
        urban.step(0.0, 0.0, 1.0)
        sc.tick(urban)
    assert not sc.triggered
