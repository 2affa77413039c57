"""Behaviour tests for the scenario types that only had the generic set-up-and-run test: each
type alone on a short route in a quiet world does what its docstring says (issue 5, Tests)."""

from __future__ import annotations

import numpy as np
import pytest

from scenarios.registry import make_scenario
from scenarios.toolkit import row_of, side_lane
from sim.route import Route, planner_for
from sim.types import ActorKind, JunctionControl, LightState, RoadOption
from sim.world import World
from tests.scenarios import test_scenarios as base
from tests.scenarios.test_scenarios import fitting, run, straight_route, trigger_at

urban = base.urban  # the module-scoped quiet-world fixtures
highway = base.highway

CHANGES = (RoadOption.CHANGELANELEFT, RoadOption.CHANGELANERIGHT)


# ---- helpers ------------------------------------------------------------------------------
def cut_in_times(sc, check_box: list[float]):
    """A check recording the time (s after the cut-in car appeared) when it is centred on the
    ego's lane ahead of the ego."""

    def check(w: World, k: int) -> None:
        tr = w.traffic
        if sc.cut_id >= 0 and not check_box:
            r = row_of(tr, sc.cut_id)
            if r >= 0 and tr.lane[r] == w.ego_lane and abs(tr.d[r]) < 0.3 and tr.s[r] > w.ego_s:
                check_box.append(w.t - sc.cut_t)

    return check


def highway_lane_route(w: World, side: str) -> Route:
    """A straight route on the longest highway lane that has a lane on its `side`."""
    lt = w.map.lanes
    order = np.argsort(-np.where(lt.junction < 0, lt.length, 0))
    for lane in order:
        if side_lane(w.map, int(lane), side) >= 0 and lt.length[lane] > 400:
            return planner_for(w.map).plan_lanes((int(lane), 100.0), (int(lane), 400.0))
    raise AssertionError(f"no highway lane with a lane on its {side}")


def lane_change_route(w: World) -> Route:
    """A highway route that changes lanes (what the merge / exit flows key on)."""
    rng = np.random.default_rng(1)
    for _ in range(40):
        r = planner_for(w.map).random_route(rng, 250.0)
        ch = np.flatnonzero(np.isin(r.options, CHANGES))
        if len(ch) and ch[0] > 5:
            return r
    raise AssertionError("no highway route with a lane change")


def dist_to_lane(lt, lane: int, xy: np.ndarray) -> float:
    """Distance (m) of `xy` from lane `lane`'s centre line (nearest polyline point)."""
    k = lt.start[lane] + np.arange(lt.count[lane])
    return float(np.sqrt(np.min(np.sum((lt.points[k] - xy) ** 2, axis=1))))


def walker_xy(w: World, aid: int) -> np.ndarray | None:
    hit = np.flatnonzero(w.walkers.id == aid)
    return w.walkers.xy[hit[0]].copy() if len(hit) else None


def mover_xy(w: World, aid: int) -> np.ndarray | None:
    hit = np.flatnonzero(w.scripted.id == aid)
    return w.scripted.xy[hit[0]].copy() if len(hit) else None


# ---- cut-ins ------------------------------------------------------------------------------
def test_static_cut_in_enters_ego_lane_ahead(urban: World) -> None:
    route = straight_route(urban)
    sc = make_scenario("StaticCutIn", "s", trigger_at(route, 3), {"distance": 50.0})
    done: list[float] = []
    run(urban, sc, route, 220, check=cut_in_times(sc, done))
    assert sc.cut_id >= 0, "the queued car never pulled out"
    assert done and done[0] <= sc.cut_window_s


def test_highway_cut_in_enters_ego_lane_ahead(highway: World) -> None:
    route = highway_lane_route(highway, "right")
    sc = make_scenario("HighwayCutIn", "h", trigger_at(route, 2))
    done: list[float] = []
    run(highway, sc, route, 160, check=cut_in_times(sc, done), ego_speed=10.0)
    assert sc.cut_id >= 0
    assert done and done[0] <= sc.cut_window_s
    r = row_of(highway.traffic, sc.cut_id)
    assert float(highway.traffic.v[r]) < highway.ego.speed + 1.0


# ---- pedestrians and cyclists -------------------------------------------------------------
def test_parking_crossing_pedestrian_reaches_ego_lane(urban: World) -> None:
    route = straight_route(urban)
    sc = make_scenario("ParkingCrossingPedestrian", "p", trigger_at(route, 3))
    reached: list[bool] = []

    def check(w: World, k: int) -> None:
        xy = walker_xy(w, sc.walker) if sc.walker >= 0 else None
        if xy is not None:
            lane, _s, d = w.map.project(xy, float(route.heading[0]))
            reached.append(lane == sc.cross_lane and abs(d) < 1.0)

    run(urban, sc, route, 100, drive=False, check=check)
    assert any(reached)
    assert sc.blocker in urban.scripted.id
    assert int(urban.scripted.kind[np.flatnonzero(urban.scripted.id == sc.blocker)[0]]) == \
        ActorKind.VEHICLE


def test_pedestrian_crossing_three_walkers_on_crosswalk(urban: World) -> None:
    sc, route = fitting(urban, "PedestrianCrossing", JunctionControl.SIGNALIZED,
                        RoadOption.STRAIGHT)
    tracks: dict[int, list[np.ndarray]] = {}

    def check(w: World, k: int) -> None:
        for aid in sc.actors:
            xy = walker_xy(w, aid)
            if xy is not None:
                tracks.setdefault(aid, []).append(xy)

    run(urban, sc, route, 60, drive=False, check=check)
    assert len(sc.actors) == 3 and len(tracks) == 3
    cw = urban.map.crosswalks[sc.crosswalk]
    a, b = np.asarray(cw.ends[0], float), np.asarray(cw.ends[1], float)
    axis = (b - a) / np.linalg.norm(b - a)
    for pts in tracks.values():
        p = np.array(pts)
        rel = p - a
        along = rel @ axis
        across = np.abs(rel[:, 0] * axis[1] - rel[:, 1] * axis[0])
        assert (across < 1.5).all() and (along > -1.0).all()
        assert (along < np.linalg.norm(b - a) + 1.0).all()
        step = np.linalg.norm(np.diff(p, axis=0), axis=1) / urban.dt
        moving = step[step > 0.1]
        assert len(moving) > 10
        assert 1.3 - 1e-6 <= np.median(moving) <= 2.0 + 1e-6


@pytest.mark.parametrize("name", ["VehicleTurningRoute", "VehicleTurningRoutePedestrian"])
def test_turning_route_crosser_crosses_exit_after_turn(urban: World, name: str) -> None:
    sc, route = fitting(urban, name, JunctionControl.PRIORITY, RoadOption.RIGHT)
    seen: dict[str, object] = {}

    def check(w: World, k: int) -> None:
        if sc.mover >= 0 and "ego_lane" not in seen:
            seen["ego_lane"] = w.ego_lane
        if sc.mover >= 0:
            xy = walker_xy(w, sc.mover) if name.endswith("Pedestrian") else \
                mover_xy(w, sc.mover)
            if xy is not None and dist_to_lane(w.map.lanes, sc.exit, xy) < 0.5:
                seen.setdefault("on_exit", w.t)
                tab = w.actors()
                seen["kind"] = int(tab.kind[np.flatnonzero(tab.id == sc.mover)[0]])
            if xy is None and "on_exit" in seen:
                seen.setdefault("gone", w.t)

    run(urban, sc, route, 260, check=check, cruise=6.0)
    assert seen.get("ego_lane") == sc.conn, "the crosser did not start as the ego turned"
    assert "on_exit" in seen, "the crosser never crossed the exit lane"
    kind = ActorKind.PEDESTRIAN if name.endswith("Pedestrian") else ActorKind.BICYCLE
    assert seen["kind"] == kind
    assert "gone" in seen, "the crosser did not leave the world once across"
    assert sc.mover not in urban.actors().id and not sc.crossing


# ---- junction vehicles and lights ---------------------------------------------------------
def test_opposite_vehicle_taking_priority_crosses_ahead(urban: World) -> None:
    """The role-2 vehicle from the cross street, timed to reach the junction when the ego does,
    enters its crossing movement before the ego enters the junction."""
    sc, route = fitting(urban, "OppositeVehicleTakingPriority", JunctionControl.PRIORITY,
                        RoadOption.STRAIGHT)
    t: dict[str, float] = {}

    def check(w: World, k: int) -> None:
        r = row_of(w.traffic, sc.runner) if sc.runner >= 0 else -1
        if r >= 0 and w.traffic.lane[r] == sc.cross:
            t.setdefault("runner", w.t)
        if w.ego_lane == sc.conn:
            t.setdefault("ego", w.t)

    run(urban, sc, route, 260, check=check, ego_speed=10.0)
    assert urban.map.junctions[sc.junction].control != JunctionControl.SIGNALIZED
    assert urban.map.lanes.conflict[sc.conn, sc.cross]
    tab = urban.actors()
    assert int(tab.role[np.flatnonzero(tab.id == sc.runner)[0]]) == 2
    assert "runner" in t, "the runner never crossed the junction"
    assert t["runner"] < t.get("ego", np.inf), (
        f"the runner entered the junction at t={t['runner']:.2f} s, after the ego "
        f"(t={t.get('ego', np.nan):.2f} s)")


def test_priority_at_junction_holds_ego_green_then_releases(urban: World) -> None:
    sc, route = fitting(urban, "PriorityAtJunction", JunctionControl.SIGNALIZED,
                        RoadOption.STRAIGHT)
    states: list[tuple[bool, bool]] = []
    released: list[bool] = []
    lt = urban.map.lanes

    def check(w: World, k: int) -> None:
        lights = [x.id for x in w.map.lights if x.junction_id == sc.junction]
        mine = int(lt.light[lt.predecessors[sc.conn, 0]])
        if w.ego_lane == sc.conn:
            others = [x for x in lights if x != mine]
            states.append((int(w.light_state[mine]) == LightState.GREEN,
                           all(int(w.light_state[x]) == LightState.RED for x in others)))
        if sc.finished and not released:
            released.append(bool((w.signals.forced[lights] == -1).all()))

    run(urban, sc, route, 300, check=check)
    assert states, "the ego never entered the junction"
    assert all(g for g, _ in states) and all(r for _, r in states)
    assert released == [True]


@pytest.mark.parametrize("name", ["SignalizedJunctionLeftTurn",
                                  "NonSignalizedJunctionRightTurn"])
def test_turn_flow_on_conflicting_lane_gaps_within_interval(urban: World, name: str) -> None:
    left = "Left" in name
    ctrl = JunctionControl.SIGNALIZED if left else JunctionControl.PRIORITY
    sc, route = fitting(urban, name, ctrl, RoadOption.LEFT if left else RoadOption.RIGHT)
    lt = urban.map.lanes
    green: list[bool] = []

    def check(w: World, k: int) -> None:
        if left and sc.triggered and not sc.finished:
            green.append(all(int(w.light_state[x]) == LightState.GREEN
                             for x in sc._lights(w)))

    run(urban, sc, route, 300, drive=False, check=check)
    (c,) = sc.flow_conns
    if left:  # oncoming, across the ego's turn
        assert lt.conflict[sc.conn, c] and all(green) and green
    else:  # from the left into the ego's exit lane
        assert int(lt.successors[c, 0]) == int(lt.successors[sc.conn, 0])
    f = sc.flows[0]
    assert c in f.path
    lo, hi = sc.p("source_dist_interval")
    assert len(f.spawned) >= 3
    step = f.speed * urban.dt + 0.5
    assert all(lo <= gap <= hi + step for _a, _t, gap in f.spawned[1:])


def test_interurban_actor_flow_on_oncoming_crossed_lane(urban: World) -> None:
    sc, route = fitting(urban, "InterurbanActorFlow", JunctionControl.PRIORITY, RoadOption.LEFT)
    run(urban, sc, route, 300, drive=False)
    lt = urban.map.lanes
    (c,) = sc.flow_conns
    assert lt.conflict[sc.conn, c] and c in sc.flows[0].path
    e0, e = int(lt.predecessors[sc.conn, 0]), int(lt.predecessors[c, 0])
    h0 = lt.point_heading[lt.start[e0] + lt.count[e0] - 1]
    h = lt.point_heading[lt.start[e] + lt.count[e] - 1]
    assert abs((h - h0 + np.pi) % (2 * np.pi) - np.pi) > 0.75 * np.pi  # oncoming
    lo, hi = sc.p("source_dist_interval")
    f = sc.flows[0]
    assert len(f.spawned) >= 3
    assert all(lo <= gap <= hi + f.speed * urban.dt + 0.5 for _a, _t, gap in f.spawned[1:])


def test_interurban_advanced_flows_cross_and_merge(urban: World) -> None:
    sc, route = fitting(urban, "InterurbanAdvancedActorFlow", JunctionControl.PRIORITY,
                        RoadOption.LEFT)
    run(urban, sc, route, 300, drive=False)
    lt = urban.map.lanes
    assert len(sc.flows) == 2
    across, into = sc.flow_conns
    assert lt.conflict[sc.conn, across]
    assert int(lt.successors[across, 0]) != int(lt.successors[sc.conn, 0])
    assert int(lt.successors[into, 0]) == int(lt.successors[sc.conn, 0])
    for f, c in zip(sc.flows, sc.flow_conns, strict=True):
        assert c in f.path and len(f.spawned) >= 2


# ---- lane flows ---------------------------------------------------------------------------
def test_invading_turn_offset_into_ego_lane(urban: World) -> None:
    route = straight_route(urban)
    sc = make_scenario("InvadingTurn", "i", trigger_at(route, 3), {"distance": 60.0})
    lt = urban.map.lanes
    over: list[float] = []

    def check(w: World, k: int) -> None:
        tr = w.traffic
        for aid in sc.flows[0].ids:
            r = row_of(tr, aid)
            if r < 0 or tr.lane[r] != sc.oncoming:
                continue
            i = int(np.argmin(np.sum((route.points - tr.xy[r]) ** 2, axis=1)))
            ego_lane = int(route.lanes[i])
            dist = dist_to_lane(lt, ego_lane, tr.xy[r])
            # how far its body edge nearest the ego lies past the ego lane's left edge
            over.append(float(lt.width[ego_lane]) / 2 - (dist - float(tr.width[r]) / 2))

    run(urban, sc, route, 120, drive=False, check=check)
    assert len(over) > 20
    w_on = float(lt.width[sc.oncoming])
    assert np.median(over) == pytest.approx(0.25 * w_on, abs=0.15)


@pytest.mark.parametrize("name", ["EnterActorFlow", "EnterActorFlowV2", "MergerIntoSlowTraffic",
                                  "MergerIntoSlowTrafficV2", "HighwayExit"])
def test_lane_flows_on_target_lanes(highway: World, name: str) -> None:
    route = lane_change_route(highway)
    sc = make_scenario(name, "f", trigger_at(route, 2))
    lt = highway.map.lanes
    speeds: dict[int, list[float]] = {}

    def check(w: World, k: int) -> None:
        tr = w.traffic
        for f in sc.flows:
            for aid in f.ids:
                r = row_of(tr, aid)
                if r >= 0:
                    speeds.setdefault(int(tr.lane[r]), []).append(float(tr.v[r]))

    run(highway, sc, route, 300, check=check, cruise=12.0, ego_speed=12.0)
    ch = np.flatnonzero(np.isin(route.options, CHANGES))
    target = int(route.lanes[int(ch[-1]) + 1])
    group = next(list(g) for g in highway.map.roads[int(lt.road[target])].groups if target in g)
    want = {target} | (set(group) if name.endswith("V2") else set())
    got = {ln for f in sc.flows for ln in f.path if ln in group}
    assert got == want and len(sc.flows) == len(want)
    lo, hi = sc.p("source_dist_interval")
    for f in sc.flows:
        assert len(f.spawned) >= 3
        assert all(lo <= gap <= hi + f.speed * highway.dt + 0.5 for _a, _t, gap in f.spawned[1:])
    for lane, v in speeds.items():
        expect = min(float(sc.p("flow_speed")), float(lt.speed_limit[lane]))
        assert np.median(v) == pytest.approx(expect, abs=1.0), lane


def test_hard_brake_stops_the_road_traffic_ahead(highway: World) -> None:
    """At the brake command every background car ahead of the ego on its road's lanes within
    the background activity's radius stops with the lead for the whole stop; cars behind the
    ego or beyond the radius are left to drive (the leaderboard's StopFrontVehicles)."""
    route = highway_lane_route(highway, "right")
    lane = int(route.lanes[0])
    side = side_lane(highway.map, lane, "right")
    s0 = float(route.s[0])
    sc = make_scenario("HardBreakRoute", "h", trigger_at(route, 2),
                       {"speed": 10.0, "stop_duration_s": 6.0})
    cars: dict[str, int] = {}
    speeds: dict[str, list[tuple[float, float]]] = {}

    def check(w: World, k: int) -> None:
        tr = w.traffic
        if k == 0:  # all at the ego's speed: their offsets from the ego hold until the brake
            for name, ln, ds in (("ahead", lane, 45.0), ("beside_ahead", side, 30.0),
                                 ("beside_behind", side, -20.0), ("far", lane, 100.0)):
                cars[name] = tr.place([ln], s0 + ds, 10.0, v_des=10.0, role=0)
        for name, aid in cars.items():
            speeds.setdefault(name, []).append((w.t - sc.t_trigger, float(tr.v[row_of(tr, aid)])))

    run(highway, sc, route, 260, check=check, cruise=10.0, ego_speed=10.0)
    assert set(sc.stopping) == {sc.lead, cars["ahead"], cars["beside_ahead"]}
    brake, end = float(sc.p("brake_after_s")), 2.0 + float(sc.p("stop_duration_s"))
    for name in ("ahead", "beside_ahead"):
        assert all(v == 0.0 for t, v in speeds[name] if brake + 2.5 < t < end), name
        assert max(v for t, v in speeds[name] if t > end + 1.5) > 1.0, f"{name} never restarted"
    assert min(v for _t, v in speeds["far"]) > 9.0


def test_a_flow_waits_while_its_source_is_occupied(highway: World) -> None:
    """A flow's next actor does not appear while the ego stands on its source (it appeared
    inside the ego, a collision out of nowhere: EnterActorFlow on a highway), and does once
    the ego has left."""
    from scenarios.toolkit import ActorFlow

    w, lt = highway, highway.map.lanes
    lane = int(np.flatnonzero((lt.junction < 0) & (lt.length > 120.0))[0])
    xy, h = lt.pose(np.array([lane]), np.array([40.0]))
    w.reset(0, xy[0], float(h[0]))
    flow = ActorFlow([lane], 40.0, 10.0, (20.0, 30.0), np.random.default_rng(0))
    for _ in range(20):
        w.step(0.0, 0.0, 1.0)
        flow.tick(w)
    assert flow.spawned == []
    away, h2 = lt.pose(np.array([lane]), np.array([100.0]))
    w.reset(0, away[0], float(h2[0]))
    flow.tick(w)
    assert len(flow.spawned) == 1
