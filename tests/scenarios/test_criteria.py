"""Criteria on real worlds (quiet maps, stand-in drivers and scenarios) and on fake worlds."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np

from scenarios.criteria import (
    COLLISION_LAYOUT,
    COLLISION_PEDESTRIAN,
    COLLISION_VEHICLE,
    COMPLETED,
    MIN_SPEED,
    OUTSIDE_ROUTE,
    RED_LIGHT,
    ROUTE_DEVIATION,
    ROUTE_TIMEOUT,
    SCENARIO_TIMEOUT,
    STOP_SIGN,
    VEHICLE_BLOCKED,
    YIELD_EMERGENCY,
    CollisionCriterion,
    CriteriaConfig,
    MinSpeedCriterion,
    YieldEmergencyCriterion,
)
from scenarios.runner import make_driver, run_route
from sim.actors import ActorTable
from sim.collisions import CollisionEvent
from sim.follower import RouteFollower
from sim.route import Route, planner_for
from sim.types import ActorKind
from sim.world import World
from tests.scenarios.criteria_helpers import (
    AllRed,
    ParkedCarAhead,
    RamDriver,
    StillDriver,
    StraightDriver,
    TimesOut,
    config,
    make_world,
    route_through,
    short_route,
)


def kinds(res) -> list[str]:
    return [x.kind for x in res.infractions]


def test_still_agent_ends_blocked_with_rc_near_zero():
    cfg = config()
    res = run_route(cfg, short_route(), StillDriver(), 0,
                    criteria_config=CriteriaConfig(blocked_s=5.0))
    assert res.termination == VEHICLE_BLOCKED
    assert res.results["scores"]["RC"] < 1.0
    assert res.results["scores"]["IS"] == 1.0  # blocked ends the route, no IS penalty
    assert abs(res.results["duration_s"] - 5.0) < 0.06
    assert kinds(res) == [VEHICLE_BLOCKED]


def test_route_timeout_ends_the_route():
    res = run_route(config(), short_route(), StillDriver(), 0,
                    criteria_config=CriteriaConfig(route_timeout_override_s=2.0))
    assert res.termination == ROUTE_TIMEOUT and abs(res.results["duration_s"] - 2.0) < 0.06
    assert CriteriaConfig().route_timeout_s(300.0) == 300.0 / 2.0 + 60.0


def test_follower_completes_a_quiet_route():
    route = short_route()
    res = run_route(config(), route, make_driver("follower"), 0)
    assert res.termination == COMPLETED
    assert res.results["scores"]["RC"] == 100.0 and res.results["completed"]
    assert abs(res.results["route_length_m"] - route.length_m) < 1e-3
    assert 0.9 * route.length_m < res.results["km_driven"] * 1000 < route.length_m + 5.0


def test_driving_into_the_car_ahead_is_one_vehicle_collision():
    route = short_route()
    parked = ParkedCarAhead(25)
    res = run_route(config(), route, RamDriver(), 0, scenarios=[parked], max_s=30.0)
    hits = [x for x in res.infractions if x.kind == COLLISION_VEHICLE]
    assert len(hits) == 1 and hits[0].actors == (parked.id,)
    assert kinds(res) == [COLLISION_VEHICLE]
    assert abs(res.results["scores"]["IS"] - 0.6) < 1e-12


def _event(t: float, other: int, kind: ActorKind, xy=(0.0, 0.0), v=5.0) -> CollisionEvent:
    return CollisionEvent(t, 0, ActorKind.VEHICLE, other, kind, xy, v, 0.0)


def test_collisions_merge_within_5_s_or_5_m_and_skip_standing_ego():
    c = CollisionCriterion(CriteriaConfig())
    world = SimpleNamespace()
    c.update(world, [_event(1.0, 7, ActorKind.VEHICLE)])
    c.update(world, [_event(4.0, 7, ActorKind.VEHICLE, (20.0, 0.0))])  # within 5 s
    c.update(world, [_event(20.0, 7, ActorKind.VEHICLE, (3.0, 0.0))])  # within 5 m
    c.update(world, [_event(40.0, 7, ActorKind.VEHICLE, (30.0, 0.0))])  # a new collision
    c.update(world, [_event(41.0, 8, ActorKind.PEDESTRIAN, (30.0, 0.0))])  # another actor
    c.update(world, [_event(50.0, -3, ActorKind.STATIC, (90.0, 0.0))])
    c.update(world, [_event(60.0, 9, ActorKind.BICYCLE, (200.0, 0.0), v=0.05)])  # ego standing
    got = [(x.kind, x.t_s, x.actors) for x in c.infractions]
    assert got == [(COLLISION_VEHICLE, 1.0, (7,)), (COLLISION_VEHICLE, 40.0, (7,)),
                   (COLLISION_PEDESTRIAN, 41.0, (8,)), (COLLISION_LAYOUT, 50.0, (-3,))]
    # events not involving the ego are ignored; the ego may be either side
    c.update(world, [CollisionEvent(70.0, 4, ActorKind.VEHICLE, 5, ActorKind.VEHICLE, (0, 0),
                                    3.0, 3.0),
                     CollisionEvent(71.0, 11, ActorKind.BICYCLE, 0, ActorKind.VEHICLE,
                                    (500.0, 0.0), 0.0, 2.0)])
    assert c.infractions[-1].kind == COLLISION_VEHICLE and c.infractions[-1].actors == (11,)
    assert len(c.infractions) == 5


def test_red_light_fires_for_the_follower_not_for_the_expert():
    cfg = config("urban")
    world = World(cfg)
    route = route_through(world.map, "light")
    ran = run_route(cfg, route, make_driver("follower"), 0, scenarios=[AllRed()], world=world)
    assert kinds(ran).count(RED_LIGHT) == 1
    stopped = run_route(cfg, route, make_driver("expert"), 0, scenarios=[AllRed()],
                        world=world, max_s=20.0)
    assert RED_LIGHT not in kinds(stopped)
    assert stopped.termination == "max_time" and stopped.results["scores"]["RC"] < 80


def test_stop_sign_fires_for_the_follower_not_for_the_expert():
    cfg = config("residential")
    world = World(cfg)
    route = route_through(world.map, "stop_sign")
    ran = run_route(cfg, route, make_driver("follower"), 0, world=world)
    assert kinds(ran) == [STOP_SIGN] and ran.termination == COMPLETED
    assert abs(ran.results["scores"]["IS"] - 0.8) < 1e-12
    stopped = run_route(cfg, route, make_driver("expert"), 0, world=world)
    assert STOP_SIGN not in kinds(stopped) and stopped.termination == COMPLETED


def test_scenario_timeout_hook_counts_once():
    res = run_route(config(), short_route(), make_driver("follower"), 0,
                    scenarios=[TimesOut(1.0)])
    assert kinds(res).count(SCENARIO_TIMEOUT) == 1
    assert abs(res.results["scores"]["IS"] - 0.7) < 1e-12


def test_leaving_the_route_is_off_route_then_deviation():
    """An L-shaped route: east, then north; the driver keeps going east."""
    base = short_route()
    x0, y0 = base.points[0]
    h0 = float(base.heading[0])
    fwd = np.array([np.cos(h0), np.sin(h0)])
    left = np.array([np.sin(h0), -np.cos(h0)])
    leg1 = np.array([x0, y0]) + np.arange(20)[:, None] * fwd
    leg2 = leg1[-1] + np.arange(1, 101)[:, None] * left
    pts = np.vstack([leg1, leg2])
    n = len(pts)
    route = Route(pts, np.full(n, 4), np.full(n, int(base.lanes[0])), np.arange(n, dtype=float),
                  np.r_[np.full(20, h0), np.full(100, h0 - np.pi / 2)])
    res = run_route(config(), route, StraightDriver(), 0, max_s=30.0)
    assert res.termination == ROUTE_DEVIATION
    off = [x for x in res.infractions if x.kind == OUTSIDE_ROUTE]
    assert len(off) == 1 and off[0].value > 0
    assert res.results["scores"]["RC"] < 20


class OtherRouteDriver(RamDriver):
    """Follows `other` (a route of its own) at 10 m/s instead of the route it is given."""

    def __init__(self, other: Route) -> None:
        super().__init__(10.0)
        self.other = other

    def reset(self, world_map, route: Route) -> None:
        self.f = RouteFollower(self.other)


def test_a_parallel_lane_is_on_the_route():
    """As CARLA's OutsideRouteLanesTest / RouteCompletionTest: driving a same-direction lane
    beside the route's (YieldToEmergencyVehicle asks for it) is neither off the route nor
    without progress."""
    cfg = config("highway")
    world = make_world(cfg)
    lt = world.map.lanes

    def straight_on(i: int) -> int:  # the successor outside junctions, -1 when none
        nxt = int(lt.successors[i, 0])
        return nxt if nxt >= 0 and lt.junction[nxt] < 0 else -1

    # a lane with a lane on its right, both running on into a next segment (the route crosses
    # from one lane segment to the next beside the lane the driver keeps to)
    lane = next(i for i in range(len(lt)) if lt.junction[i] < 0 and lt.right[i] >= 0
                and straight_on(i) >= 0 and straight_on(int(lt.right[i])) >= 0)
    right = int(lt.right[lane])
    planner = planner_for(world.map)
    start = float(lt.length[lane]) - 150.0
    route = planner.plan_lanes((lane, start), (straight_on(lane), 100.0))
    beside = planner.plan_lanes((right, start), (straight_on(right), 110.0))
    res = run_route(cfg, route, OtherRouteDriver(beside), 0, world=world, max_s=60.0)
    assert res.termination == COMPLETED
    assert OUTSIDE_ROUTE not in kinds(res) and res.results["scores"]["RC"] == 100.0


def _table(ids, xy, speed, lane, s, role, kind=None) -> ActorTable:
    n = len(ids)
    z = np.zeros(n)
    return ActorTable(np.array(ids, np.int64),
                      np.array(kind if kind is not None else [0] * n), np.zeros(n, np.int64),
                      np.array(xy, float).reshape(n, 2), z, np.array(speed, float), z + 4.5,
                      z + 1.9, z + 1.5, np.array(lane, np.int64), np.array(s, float),
                      np.array(role, np.int64))


def test_yield_to_emergency_vehicle_rule():
    crit = YieldEmergencyCriterion(CriteriaConfig(yield_distance_m=15.0, yield_time_s=5.0))
    # ego (id 0) on lane 3 at s 100; emergency vehicle 5 behind at s 90; a normal car at s 95
    table = _table([0, 5, 6], [[0, 0], [-10, 0], [-5, 0]], [5, 5, 5], [3, 3, 3],
                   [100, 90, 95], [0, 2, 0])
    w = SimpleNamespace(actors=lambda: table, ego_lane=3, ego_s=100.0, t=0.0,
                        ego=SimpleNamespace(x=0.0, y=0.0))
    for k in range(0, 140):  # 7 s at 20 Hz
        w.t = k * 0.05
        crit.update(w, [])
    assert [(x.kind, x.actors) for x in crit.infractions] == [(YIELD_EMERGENCY, (5,))]
    assert 5.0 < crit.infractions[0].t_s <= 5.1
    # farther than 15 m or on another lane: never
    far = YieldEmergencyCriterion(CriteriaConfig())
    t2 = _table([0, 5], [[0, 0], [-20, 0]], [5, 5], [3, 3], [100, 80], [0, 2])
    w2 = SimpleNamespace(actors=lambda: t2, ego_lane=3, ego_s=100.0, t=0.0,
                         ego=SimpleNamespace(x=0.0, y=0.0))
    for k in range(200):
        w2.t = k * 0.05
        far.update(w2, [])
    assert far.infractions == []


def _min_speed_run(parts: list[tuple[float, float, float]], end_m: float,
                   length_m: float = 400.0) -> list[float | None]:
    """MinSpeedCriterion (4 checkpoints over `length_m`) on a fake world: for each (from m,
    to m, ego m/s) the progress grows 1 m per tick at that ego speed; the route ends at
    `end_m`. Traffic: a background car at 10 m/s near the ego, a standing one 500 m away
    (both count: mean 5 m/s), a scenario car at 30 m/s and a walker (neither counts)."""
    progress = SimpleNamespace(progress_m=0.0, length_m=length_m)
    crit = MinSpeedCriterion(progress, CriteriaConfig())
    table = _table([0, 1, 2, 3, 4], [[0, 0], [10, 0], [500, 0], [20, 0], [5, 2]],
                   [0, 10, 0, 30, 1], [0] * 5, [0] * 5, [0, 0, 3, 1, 0],
                   kind=[ActorKind.VEHICLE] * 4 + [ActorKind.PEDESTRIAN])
    ego = SimpleNamespace(x=0.0, y=0.0, speed=0.0)
    w = SimpleNamespace(actors=lambda: table, ego=ego, t=0.0)
    for lo, hi, v in parts:
        ego.speed = v
        for m in np.arange(lo, hi):
            progress.progress_m = float(m)
            crit.update(w, [])
    progress.progress_m = end_m
    crit.finish(w)
    assert all(x.kind == MIN_SPEED for x in crit.infractions)
    return [x.value for x in crit.infractions]


def test_min_speed_checkpoints_against_all_background_traffic():
    # quarters of 100 m: 2.5 / 5 -> 50 %; 6 / 5 -> none; 4 / 5 -> 80 %; last quarter closes at
    # the end (96 % > 95 %): 1 / 5 -> 20 %
    parts = [(0, 101, 2.5), (101, 202, 6.0), (202, 303, 4.0), (303, 384, 1.0)]
    assert _min_speed_run(parts, 384.0) == [50.0, 80.0, 20.0]
    # a route that ends before 95 % leaves its last checkpoint open
    assert _min_speed_run(parts, 370.0) == [50.0, 80.0]
    # as fast as the traffic's mean (standing background cars included) is no infraction
    assert _min_speed_run([(0, 400, 5.0)], 400.0) == []


def test_route_end_monitors_alone_end_runs_as_all_criteria_do():
    """infractions=False keeps the run (digests, termination, RC) and drops only the
    infractions that do not end a route."""
    route = short_route()
    for make, limit, cfg in ((lambda: ([ParkedCarAhead(25)], RamDriver()), 30.0,
                              CriteriaConfig()),
                             (lambda: ([], StillDriver()), None, CriteriaConfig(blocked_s=5.0)),
                             (lambda: ([], make_driver("follower")), None, CriteriaConfig())):
        scenarios, driver = make()
        full = run_route(config(), route, driver, 0, scenarios=scenarios, max_s=limit,
                         criteria_config=cfg)
        scenarios, driver = make()
        ends = run_route(config(), route, driver, 0, scenarios=scenarios, max_s=limit,
                         criteria_config=replace(cfg, infractions=False))
        assert (ends.termination, ends.digests) == (full.termination, full.digests)
        assert ends.results["scores"]["RC"] == full.results["scores"]["RC"]
        assert kinds(ends) == [k for k in kinds(full) if k in (VEHICLE_BLOCKED, ROUTE_DEVIATION,
                                                                ROUTE_TIMEOUT, OUTSIDE_ROUTE)]
