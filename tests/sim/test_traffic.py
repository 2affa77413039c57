"""Tests for sim.traffic: lights, stop signs, priority, crash-free flow, lane changes, merges,
turns, density upkeep, cyclists and yellow-light decisions. Small scenes, a few hundred steps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.types import ActorKind, JunctionControl, LaneKind, LightState, RoadOption
from sim.world import World
from tests.sim.helpers import clear, junctions_of, place, quiet_world, row, through_path


def _run(w: World, steps: int) -> None:
    for _ in range(steps):
        w.step(0.0, 0.0, 1.0)


def _junction_lights(w: World, jid: int) -> list[int]:
    return [x.id for x in w.map.lights if x.junction_id == jid]


@pytest.fixture()
def urban() -> World:
    return quiet_world("urban")


def test_red_light_stops_before_line_then_goes_on_green(urban: World) -> None:
    """A car approaching a red light stops with its front before the stop line, goes on green."""
    w, lt = urban, urban.map.lanes
    light = w.map.lights[0]
    lane = light.lane_id
    ids = _junction_lights(w, light.junction_id)
    w.signals.force(ids, LightState.RED)
    path = through_path(w.map, lane)
    a = place(w.traffic, path, lt.hold_s[lane] - 50.0, 11.0)
    tr = w.traffic
    front_max = -np.inf
    for _ in range(400):
        w.step(0.0, 0.0, 1.0)
        r = row(tr, a)
        assert tr.lane[r] == lane, "ran the red light"
        front_max = max(front_max, tr.s[r] + tr.half[r])
    r = row(tr, a)
    assert tr.v[r] < 0.1
    assert front_max <= lt.hold_s[lane] + 0.1
    assert front_max > lt.hold_s[lane] - 4.0, "stopped far short of the line"
    w.signals.force(ids, LightState.GREEN)
    lanes_seen = set()
    for _ in range(200):
        w.step(0.0, 0.0, 1.0)
        lanes_seen.add(int(tr.lane[row(tr, a)]))
    assert path[1] in lanes_seen and path[2] in lanes_seen


def test_stop_sign_full_stop_near_line(urban: World) -> None:
    """At a stop sign a car stops (< 0.3 m/s) within 2.5 m of the line before entering."""
    w, lt = urban, urban.map.lanes
    sign = next(x for x in w.map.stop_signs
                if w.map.junctions[x.junction_id].control == JunctionControl.ALL_WAY_STOP)
    lane = sign.lane_id
    path = through_path(w.map, lane)
    a = place(w.traffic, path, lt.hold_s[lane] - 45.0, 11.0)
    tr = w.traffic
    stopped_near = False
    entered = False
    for _ in range(500):
        w.step(0.0, 0.0, 1.0)
        r = row(tr, a)
        if tr.lane[r] == lane:
            gap = lt.hold_s[lane] - (tr.s[r] + tr.half[r])
            assert stopped_near or gap > -0.1, "front crossed the stop line before the stop"
            if tr.v[r] < 0.3 and gap <= 2.5:
                stopped_near = True
        else:
            assert stopped_near, "entered the junction without a full stop"
            entered = True
            break
    assert entered, "never entered the junction after stopping"


def _priority_pair(w: World) -> tuple[list[int], list[int]]:
    """(minor path, major path) through one PRIORITY junction whose connectors conflict, the
    major movement straight where possible."""
    m, lt = w.map, w.map.lanes
    for jid in junctions_of(m, JunctionControl.PRIORITY):
        j = m.junctions[jid]
        drive = [e for e in j.entries if lt.kind[e] == LaneKind.DRIVING]
        minors = [e for e in drive if lt.stop_sign[e] >= 0]
        majors = [e for e in drive if lt.stop_sign[e] < 0]
        best = None
        for mi in minors:
            for cm in lt.successors[mi]:
                if cm < 0 or lt.kind[cm] != LaneKind.DRIVING:
                    continue
                for ma in majors:
                    for cM in lt.successors[ma]:
                        if cM < 0 or lt.kind[cM] != LaneKind.DRIVING or not lt.conflict[cm, cM]:
                            continue
                        pair = ([mi, int(cm), int(lt.successors[cm, 0])],
                                [ma, int(cM), int(lt.successors[cM, 0])])
                        if lt.turn[cM] == RoadOption.STRAIGHT:
                            return pair
                        best = best or pair
        if best:
            return best
    raise AssertionError("no conflicting minor / major movements on any priority junction")


@pytest.mark.parametrize("major_gap_m", [30.0, 60.0])
def test_priority_minor_yields_to_major(urban: World, major_gap_m: float) -> None:
    """A minor-road car stopped at its line waits while a conflicting major-road car approaches
    and crosses; the major-road car never stops."""
    w, lt = urban, urban.map.lanes
    minor, major = _priority_pair(w)
    tr = w.traffic
    a = place(tr, minor, lt.hold_s[minor[0]] - 2.3 - 1.0, 0.0)  # front 1 m before the line
    v0 = 12.0
    b = place(tr, major, lt.hold_s[major[0]] - major_gap_m, v0, v_des=v0)
    v_min_major = np.inf
    major_done = False
    cut_in = ""
    for _ in range(400):
        w.step(0.0, 0.0, 1.0)
        ra, rb = row(tr, a), row(tr, b)
        if not major_done:
            if rb < 0 or tr.lane[rb] not in major[:2]:
                major_done = True
            else:
                v_min_major = min(v_min_major, tr.v[rb])
                if tr.lane[ra] != minor[0] and not cut_in:
                    cut_in = f"lane {tr.lane[rb]} s={tr.s[rb]:.1f} v={tr.v[rb]:.1f}"
    assert major_done, "the major-road car never cleared the junction"
    assert v_min_major > 0.5 * v0, f"the major-road car slowed to {v_min_major:.2f} m/s"
    assert not cut_in, f"minor car entered while the major car was on {cut_in}"
    assert tr.lane[row(tr, a)] != minor[0], "the minor car never went after the major car"


def test_minor_car_is_let_in_by_a_steady_major_flow(urban: World) -> None:
    """A minor-road car waiting at its line against a steady conflicting major-road flow (a car
    every 2 s, each asking for passage before the one ahead has left) is let in once it has
    waited `patience_s`: the flow holds at its line until the junction is clear for it."""
    w, lt = urban, urban.map.lanes
    minor, major = _priority_pair(w)
    tr = w.traffic
    v0, headway_m = 12.0, 24.0
    start_s = max(float(lt.hold_s[major[0]]) - 90.0, 3.0)
    last = place(tr, major, start_s, v0, v_des=v0)
    a, placed_t, entered_t = -1, 0.0, None
    crashes = []
    for k in range(int(50.0 / w.dt)):
        crashes += w.step(0.0, 0.0, 1.0)
        r = row(tr, last)
        if r < 0 or tr.lane[r] != major[0] or tr.s[r] > start_s + headway_m:
            last = place(tr, major, start_s, v0, v_des=v0)
        if k == int(10.0 / w.dt):  # the flow runs through the junction: the minor car arrives
            a, placed_t = place(tr, minor, lt.hold_s[minor[0]] - 2.3 - 1.0, 0.0), w.t
        if a >= 0 and entered_t is None and tr.lane[row(tr, a)] != minor[0]:
            entered_t = w.t - placed_t
    assert entered_t is not None, "the minor car starved behind the major flow"
    assert tr.cfg.patience_s < entered_t < tr.cfg.patience_s + 8.0, f"let in after {entered_t} s"
    assert crashes == []


MAPS = [("urban", 20), ("residential", 20), ("rural", 0), ("highway", 0)]


@pytest.mark.parametrize(("map_name", "pedestrians"), MAPS)
def test_no_collisions_between_background_actors(map_name: str, pedestrians: int) -> None:
    """60 vehicles for 100 s: no collision between two non-ego actors."""
    w = quiet_world(map_name, seed=1, vehicles=60, pedestrians=pedestrians)
    assert len(w.traffic) >= 30
    events = []
    for _ in range(2000):
        events += [e for e in w.step(0.0, 0.0, 1.0) if e.id_a != 0 and e.id_b != 0]
    assert events == []


def test_highway_lane_changes_and_merges() -> None:
    """Vehicles change to neighbour lanes, and the on-ramp acceleration lanes empty out."""
    w = quiet_world("highway", seed=0, vehicles=60)
    tr, lt = w.traffic, w.map.lanes
    merge = np.flatnonzero(tr.must_merge)
    assert len(merge) >= 2
    # one car per direction starts on the on-ramp, headed into the acceleration lane
    ramp_cars = {}
    for lane in merge:
        ramp = int(lt.predecessors[lane, 0])
        ramp_cars[place(tr, [ramp, int(lane)], lt.length[ramp] - 30.0, 15.0)] = int(lane)
    prev = dict(zip(tr.id.tolist(), tr.lane.tolist(), strict=True))
    changers: set[int] = set()
    standing = np.zeros(0)
    stuck_steps: dict[int, int] = {}
    for _ in range(1500):
        w.step(0.0, 0.0, 1.0)
        for i, lane in zip(tr.id.tolist(), tr.lane.tolist(), strict=True):
            old = prev.get(i)
            if old is not None and old != lane and lane in (lt.left[old], lt.right[old]):
                changers.add(i)
            prev[i] = lane
        on_merge = tr.must_merge[tr.lane]
        standing = tr.id[on_merge & (tr.v < 0.5) & (tr.s > lt.length[tr.lane] - 10.0)]
        for i in standing.tolist():
            stuck_steps[i] = stuck_steps.get(i, 0) + 1
    assert len(changers - set(ramp_cars)) >= 5, f"only {len(changers)} cars changed lanes"
    assert max(stuck_steps.values(), default=0) < 200, "a car stood at a merge lane end > 10 s"
    for aid, lane in ramp_cars.items():
        r = row(tr, aid)
        assert r < 0 or not tr.must_merge[tr.lane[r]], f"ramp car {aid} never left lane {lane}"


def test_turns_through_junctions() -> None:
    """Urban traffic traverses junction connectors that turn left and right."""
    w = quiet_world("urban", seed=2, vehicles=60)
    tr, lt = w.traffic, w.map.lanes
    seen: dict[int, set[int]] = {int(RoadOption.LEFT): set(), int(RoadOption.RIGHT): set()}
    for _ in range(1200):
        w.step(0.0, 0.0, 1.0)
        conn = lt.junction[tr.lane] >= 0
        for t in seen:
            seen[t].update(tr.id[conn & (lt.turn[tr.lane] == t)].tolist())
    assert len(seen[int(RoadOption.LEFT)]) >= 3
    assert len(seen[int(RoadOption.RIGHT)]) >= 3


@pytest.mark.parametrize("map_name", ["urban", "highway"])
def test_density_is_maintained(map_name: str) -> None:
    """With vehicles_count N and a radius covering the map, the count stays in [0.9 N, N]."""
    n = 40
    w = quiet_world(map_name, seed=3, vehicles=n)
    _run(w, 200)
    counts = []
    for _ in range(1200):
        w.step(0.0, 0.0, 1.0)
        counts.append(len(w.traffic))
    assert min(counts) >= 0.9 * n and max(counts) <= n, (min(counts), max(counts))


def test_cyclists_ride_bike_lanes() -> None:
    """Cyclists spawned on bike lanes keep to bike lanes wherever one continues."""
    w = quiet_world("urban", seed=0)
    tr, lt = w.traffic, w.map.lanes
    bike_lanes = np.flatnonzero((lt.kind == LaneKind.BIKE) & (lt.junction < 0) & (lt.length > 60))
    assert len(bike_lanes) > 0, "urban seed 0 has no bike lanes"
    riders = [place(tr, [int(b)], 20.0, 4.0, v_des=4.5, kind=ActorKind.BICYCLE)
              for b in bike_lanes[:12]]
    # and the spawner puts cyclists on bike lanes only
    clear_ids = set(riders)
    tr.spawn(60)
    spawned_bikes = tr.kind == ActorKind.BICYCLE
    spawned_bikes &= ~np.isin(tr.id, list(clear_ids))
    assert (lt.kind[tr.lane[spawned_bikes]] == LaneKind.BIKE).all()
    prev = {a: int(tr.lane[row(tr, a)]) for a in riders}
    for _ in range(600):
        w.step(0.0, 0.0, 1.0)
        for a in riders:
            r = row(tr, a)
            if r < 0:
                continue
            lane = int(tr.lane[r])
            old = prev[a]
            if lane != old:
                succ = lt.successors[old][lt.successors[old] >= 0]
                if (lt.kind[succ] == LaneKind.BIKE).any():
                    assert lt.kind[lane] == LaneKind.BIKE, f"cyclist {a} left the bike lanes"
                prev[a] = lane
            if lt.kind[lane] == LaneKind.BIKE:
                xy_lane, _h = lt.pose(np.array([lane]), np.array([tr.s[r]]))
                assert np.linalg.norm(tr.xy[r] - xy_lane[0]) < 0.5


def test_yellow_near_goes_far_stops(urban: World) -> None:
    """When the light turns yellow, a car that cannot stop comfortably goes through; a car far
    from the line stops before it."""
    w, lt = urban, urban.map.lanes
    clear(w)
    tr = w.traffic
    j_near, j_far = junctions_of(w.map, JunctionControl.SIGNALIZED)[:2]
    near_light = next(x for x in w.map.lights if x.junction_id == j_near)
    far_light = next(x for x in w.map.lights if x.junction_id == j_far)
    for jid in (j_near, j_far):
        w.signals.force(_junction_lights(w, jid), LightState.RED)
    w.signals.force([near_light.id, far_light.id], LightState.YELLOW)
    ln, lf = near_light.lane_id, far_light.lane_id
    v = 11.0
    near = place(tr, through_path(w.map, ln), lt.hold_s[ln] - 2.3 - 8.0, v, v_des=v)
    far = place(tr, through_path(w.map, lf), lt.hold_s[lf] - 2.3 - 45.0, v, v_des=v)
    front_far = -np.inf
    near_entered = False
    for _ in range(300):
        w.step(0.0, 0.0, 1.0)
        rn, rf = row(tr, near), row(tr, far)
        near_entered |= rn < 0 or tr.lane[rn] != ln
        if tr.lane[rf] == lf:
            front_far = max(front_far, tr.s[rf] + tr.half[rf])
    assert near_entered, "the car 8 m from the line at 11 m/s stopped on yellow"
    rf = row(tr, far)
    assert tr.lane[rf] == lf and tr.v[rf] < 0.1, "the far car did not stop on yellow"
    assert front_far <= lt.hold_s[lf] + 0.1


def _truck_only_conflict(w: World) -> tuple[list[int], list[int]]:
    """(path A, path B) through one signalized junction from two entry lanes whose connectors
    conflict for trucks (their 8 m bodies swing wide) but not for cars, B's connector's
    siblings leaving A's connector room as well."""
    m, lt = w.map, w.map.lanes
    for jid in junctions_of(m, JunctionControl.SIGNALIZED):
        conns = [c for c in m.junctions[jid].connectors if lt.kind[c] == LaneKind.DRIVING]
        for a in conns:
            for b in conns:
                ea, eb = int(lt.predecessors[a, 0]), int(lt.predecessors[b, 0])
                if ea == eb or not lt.conflict[a, b] or lt.conflict_car[a, b]:
                    continue
                siblings = [c for c in lt.successors[eb] if c >= 0]
                if lt.conflict_car[a, siblings].any():
                    continue
                return ([ea, a, int(lt.successors[a, 0])], [eb, b, int(lt.successors[b, 0])])
    raise AssertionError("no movements that conflict for trucks only")


def test_conflicts_for_cars_are_a_subset_of_those_for_trucks(urban: World) -> None:
    lt = urban.map.lanes
    assert not (lt.conflict_car & ~lt.conflict).any()
    assert (lt.conflict & ~lt.conflict_car).any(), "every truck conflict is a car one too"


@pytest.mark.parametrize(("length", "width", "granted"), [(4.6, 1.9, True), (8.0, 2.5, False)])
def test_grant_beside_a_car_but_not_a_truck_on_a_wide_turn(urban: World, length: float,
                                                            width: float, granted: bool) -> None:
    """A car at its line is given passage while a car drives a movement that only a truck's
    swept body would touch (a right turn from the lane beside), not while a truck drives it."""
    w, lt = urban, urban.map.lanes
    path_a, path_b = _truck_only_conflict(w)
    w.signals.force(_junction_lights(w, int(lt.junction[path_a[1]])), LightState.GREEN)
    tr = w.traffic
    a = place(tr, path_a, lt.hold_s[path_a[0]] - 2.3 - 1.0, 0.0)
    b = place(tr, path_b[1:], 1.0 + length / 2, 2.0, v_des=2.0, length=length, width=width)
    for _ in range(10):
        w.step(0.0, 0.0, 1.0)
        assert tr.lane[row(tr, b)] == path_b[1]
    assert bool(tr.granted[row(tr, a)]) is granted


def test_background_desired_speed_capped_at_90_kmh() -> None:
    """As the Background Activity's, spawned vehicles desire at most 90 km/h, so on a 120 km/h
    highway they keep below its limit (sim.traffic docstring)."""
    w = quiet_world("highway", vehicles=30, map_params={"speed_kmh": 120.0})
    tr, cap = w.traffic, 90 / 3.6
    car = tr.kind == ActorKind.VEHICLE
    assert car.sum() > 10
    assert (w.map.lanes.speed_limit[tr.lane[car]] > cap + 5.0).any()
    assert tr.v_des[car].max() <= cap + 1e-9
    _run(w, 600)
    assert tr.v.max() <= cap + 0.05
    assert tr.v.max() > cap - 3.0  # they do get up to it


def test_traffic_starts_no_faster_than_the_ego() -> None:
    """Reset beside a standing ego every vehicle stands (the Background Activity spawns its
    first vehicles standing); beside a moving ego none starts faster than it."""
    w = quiet_world("rural", vehicles=25)
    assert len(w.traffic) > 10
    assert np.all(w.traffic.v == 0.0)
    xy, heading = w.map.lanes.points[0], float(w.map.lanes.point_heading[0])
    w.reset(0, xy, heading, 8.0)
    v = w.traffic.v
    assert len(v) > 10 and v.max() <= 8.0 and v.min() > 0.0
    assert np.count_nonzero(v == 8.0) > len(v) // 2  # the cap binds: 70 % of v_des is more


@pytest.mark.parametrize(("kind", "lateral_m", "moves"),
                         [(ActorKind.PEDESTRIAN, 3.4, True), (ActorKind.PEDESTRIAN, 2.0, False),
                          (ActorKind.BICYCLE, 2.0, False), (ActorKind.VEHICLE, 2.8, True)])
def test_standing_car_waits_only_for_someone_close_beside(urban: World, kind: ActorKind,
                                                          lateral_m: float, moves: bool) -> None:
    """A standing car does not move off while a pedestrian (or cyclist) stands within
    `SWING_M` of its side; one standing further off (on the kerb after a crossing) does not
    hold it forever, nor does a parked scenario car beside it (ParkingExit's, beside the car
    ahead of the parked ego: that car used to stand for good and block the ego)."""
    w, lt, tr = urban, urban.map.lanes, urban.traffic
    lane = w.map.lights[0].lane_id
    s0 = float(lt.hold_s[lane]) - 50.0
    a = place(tr, through_path(w.map, lane), s0, 0.0)
    r = row(tr, a)
    h = float(tr.heading[r])
    fwd, side = np.array([np.cos(h), np.sin(h)]), np.array([-np.sin(h), np.cos(h)])
    spot = tr.xy[r] - 0.5 * fwd + lateral_m * side  # beside it, not ahead
    w.script_crossing(kind, spot, spot + side, 1.0, delay_s=1e3)
    _run(w, 100)
    assert (float(tr.s[row(tr, a)]) - s0 > 2.0) is moves


def test_a_lane_change_pauses_while_the_car_stands() -> None:
    """A car standing in a queue mid lane change keeps its lateral offset and faces along its
    lane (it used to slide on sideways, turned 45 degrees); driving again, it slides on at
    `lat_speed_mps`, turned into the slide."""
    w = quiet_world("highway")
    clear(w)
    tr, lt = w.traffic, w.map.lanes
    lane = int(np.flatnonzero((lt.kind == LaneKind.DRIVING) & (lt.junction < 0) & (lt.right >= 0)
                              & (lt.length > 200.0))[0])
    lead = place(tr, [lane], 60.0, 0.0)
    a = tr.place([lane], 60.0 - 4.6 - 1.0, 0.0, d=1.75)  # 1 m behind: it must stand

    def heading_off_lane() -> float:
        r = row(tr, a)
        lane_h = lt.pose(tr.lane[r: r + 1], tr.s[r: r + 1])[1][0]
        return abs((float(tr.heading[r] - lane_h) + math.pi) % (2 * math.pi) - math.pi)

    for _ in range(40):
        tr.override(lead, v=0.0)
        w.step(0.0, 0.0, 1.0)
    assert tr.v[row(tr, a)] == 0.0 and tr.d[row(tr, a)] == 1.75 and heading_off_lane() < 1e-9
    tr.remove(np.array([lead]))
    for _ in range(10):
        tr.override(a, v=10.0)
        w.step(0.0, 0.0, 1.0)
    assert tr.d[row(tr, a)] == pytest.approx(1.75 - 10 * tr.cfg.lat_speed_mps * w.dt)
    assert heading_off_lane() == pytest.approx(math.atan2(tr.cfg.lat_speed_mps, 10.0), abs=0.02)


def _two_lane_road(w: World) -> tuple[int, int]:
    """A long straight same-direction lane pair (lane, its right neighbour) of a map."""
    lt = w.map.lanes
    lane = int(np.flatnonzero((lt.kind == LaneKind.DRIVING) & (lt.junction < 0)
                              & (lt.right >= 0) & (lt.length > 300.0))[0])
    return lane, int(lt.right[lane])


@pytest.mark.parametrize("fast_behind", [False, True])
def test_no_lane_change_in_front_of_a_fast_car_closing_in(fast_behind: bool) -> None:
    """A car stuck behind a slow leader changes lanes, but not in front of a car closing in
    fast on the target lane (30 m behind, 17 m/s faster: it could not slow down in time at the
    comfortable deceleration; the gap rule alone, 2 m + 1 s x speed, let the car cut in)."""
    w = quiet_world("highway")
    clear(w)
    tr = w.traffic
    lane, target = _two_lane_road(w)
    lead = place(tr, [lane], 130.0, 4.0, v_des=4.0)  # the slow leader, 25 m ahead
    a = place(tr, [lane], 100.0, 8.0, v_des=25.0)
    every = round(tr.cfg.lane_change_every_s / w.dt)
    while tr._tick % every != every - 1:  # the next step decides lane changes
        w.step(0.0, 0.0, 1.0)
        tr.override(lead, s=130.0, v=4.0)
        tr.override(a, s=100.0, v=8.0)
    if fast_behind:
        place(tr, [target], 70.0, 25.0, v_des=25.0)
    w.step(0.0, 0.0, 1.0)
    assert (tr.lane[row(tr, a)] == target) != fast_behind


def test_an_ego_across_the_lane_line_occupies_both_lanes() -> None:
    """Traffic sees the ego on the lane beside its own once its body crosses the line between
    them (changing lanes), not while it keeps inside its lane."""
    w = quiet_world("highway")
    clear(w)
    lt = w.map.lanes
    lane, right = _two_lane_road(w)
    for d, lanes in ((0.5, [lane]), (1.2, [lane, right])):
        xy, h = lt.pose(np.array([lane]), np.array([150.0]), np.array([d]))
        w.reset(0, xy[0], float(h[0]))
        assert w.ego_lane == lane and w._external()["lane"].tolist() == lanes


def _parking_spot(w: World) -> tuple[int, int]:
    """A long parking lane and the driving lane beside it that a parked ego pulls out into."""
    lt = w.map.lanes
    for road in w.map.roads:
        for g in road.groups:
            park = [x for x in g if lt.kind[x] == LaneKind.PARKING and lt.length[x] > 60.0]
            drive = [x for x in g if lt.kind[x] == LaneKind.DRIVING]
            if park and drive:
                return int(park[0]), int(drive[0])
    raise AssertionError("no parking lane beside a driving lane")


@pytest.mark.parametrize("can_stop", [True, False])
def test_a_follower_that_can_stop_leaves_room_for_a_parked_ego(can_stop: bool) -> None:
    """A car on the driving lane beside a parked ego stops behind the ego's position when it can
    still stop comfortably (so no queue closes up beside the spot); a car too fast and too close
    to stop drives on past."""
    w = quiet_world("urban")
    clear(w)
    lt, tr = w.map.lanes, w.traffic
    park, drive = _parking_spot(w)
    xy, h = lt.pose(np.array([park]), np.array([40.0]), np.array([0.0]))
    w.reset(0, xy[0], float(h[0]))
    clear(w)
    assert w.ego_lane == park and w._external()["let_in"].tolist() == [drive]
    ego_s = 40.0 * lt.length[drive] / lt.length[park]
    s0, v0 = (ego_s - 30.0, 8.0) if can_stop else (ego_s - 8.0, 12.0)
    a = place(tr, [drive], s0, v0)
    _run(w, 200)
    r = row(tr, a)
    if can_stop:
        assert r >= 0 and tr.lane[r] == drive and tr.s[r] < ego_s - 4.0 and tr.v[r] < 0.1
    else:
        assert r < 0 or tr.lane[r] != drive or tr.s[r] > ego_s + 10.0
