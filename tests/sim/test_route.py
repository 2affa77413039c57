"""Route planning on the urban map: spacing, ends, turn and lane-change commands, determinism,
errors."""

from __future__ import annotations

import time

import numpy as np
import pytest

from sim.geometry import wrap_angle
from sim.map import Map
from sim.map_builder import MapBuilder
from sim.maps import build_map
from sim.route import (
    Route,
    RoutePlanner,
    plan_route,
    plan_route_through,
    planner_for,
    random_route,
)
from sim.types import LaneKind, RoadOption


@pytest.fixture(scope="module")
def world() -> Map:
    return build_map("urban", seed=0)


def _xy(m: Map, lane: int, s: float) -> np.ndarray:
    xy, _h = m.lanes.pose(np.array([lane]), np.array([s]))
    return xy[0]


def _check_spacing(route: Route) -> None:
    gaps = np.linalg.norm(np.diff(route.points, axis=0), axis=1)
    assert gaps.min() >= 0.05 and gaps.max() <= 1.5, (gaps.min(), gaps.max())


def _check_consistent(m: Map, route: Route) -> None:
    """Points off lane changes lie on their lane at their s; all lanes are driving lanes."""
    lt = m.lanes
    assert np.all(lt.kind[route.lanes] == LaneKind.DRIVING)
    assert np.all((route.s >= 0) & (route.s <= lt.length[route.lanes] + 1e-6))
    change = np.isin(route.options, [RoadOption.CHANGELANELEFT, RoadOption.CHANGELANERIGHT])
    xy, _h = lt.pose(route.lanes[~change], route.s[~change])
    assert np.max(np.linalg.norm(xy - route.points[~change], axis=1), initial=0.0) < 0.3


def _inside(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Points (N, 2) strictly inside a convex polygon (K, 2) (either winding)."""
    a, b = poly, np.roll(poly, -1, axis=0)
    cross = ((b[:, 0] - a[:, 0])[None] * (pts[:, 1:2] - a[:, 1][None])
             - (b[:, 1] - a[:, 1])[None] * (pts[:, 0:1] - a[:, 0][None]))
    return np.all(cross > 1e-6, axis=1) | np.all(cross < -1e-6, axis=1)


def _connector(m: Map, turn: RoadOption, need: str | None = None) -> tuple[int, int, int]:
    """A driving connector with `turn` whose entry lane has a `need` ('left' / 'right')
    neighbour: (entry, connector, exit)."""
    lt = m.lanes
    for c in np.flatnonzero((lt.turn == turn) & (lt.kind == LaneKind.DRIVING)
                            & (lt.junction >= 0)):
        p, s = int(lt.predecessors[c, 0]), int(lt.successors[c, 0])
        if need is None or getattr(lt, need)[p] >= 0:
            return p, int(c), s
    pytest.skip(f"no {turn.name} connector with a {need} neighbour on this map")


def test_spacing_and_ends(world: Map) -> None:
    lt = world.lanes
    p, _c, s = _connector(world, RoadOption.STRAIGHT)
    start = _xy(world, p, 15.0) + np.array([0.4, -0.3])
    goal = _xy(world, s, 40.0)
    route = plan_route(world, start, goal)
    _check_spacing(route)
    _check_consistent(world, route)
    assert np.linalg.norm(route.points[0] - start) < 1.0
    assert np.linalg.norm(route.points[-1] - goal) < 0.5
    assert route.lanes[0] == p and route.lanes[-1] == s
    want = lt.length[p] - 15.0 + lt.length[_c] + 40.0
    assert abs(route.length_m - want) < 2.0
    assert len(route.options) == len(route.lanes) == len(route.s) == len(route.heading) == len(
        route.points)
    assert route.option_at(0) == RoadOption.LANEFOLLOW
    assert RoadOption.STRAIGHT in set(route.options.tolist())


@pytest.mark.parametrize("turn, sign", [(RoadOption.RIGHT, 1.0), (RoadOption.LEFT, -1.0)])
def test_turn_options_and_heading_sign(world: Map, turn: RoadOption, sign: float) -> None:
    p, c, s = _connector(world, turn)
    route = plan_route(world, _xy(world, p, world.lanes.length[p] - 20.0), _xy(world, s, 20.0))
    _check_spacing(route)
    on_conn = route.lanes == c
    assert on_conn.any()
    assert np.all(route.options[on_conn] == turn)
    assert np.all(route.options[~on_conn] == RoadOption.LANEFOLLOW)
    dh = float(wrap_angle(route.heading[-1] - route.heading[0]))
    assert sign * dh > np.deg2rad(60)
    # the heading turns monotonically (within noise) through the connector
    steps = wrap_angle(np.diff(route.heading[on_conn]))
    assert np.all(sign * steps > -1e-3)


@pytest.mark.parametrize("turn, need, change", [
    (RoadOption.RIGHT, "left", RoadOption.CHANGELANERIGHT),
    (RoadOption.LEFT, "right", RoadOption.CHANGELANELEFT),
])
def test_lane_change_needed_for_turn(world: Map, turn: RoadOption, need: str,
                                     change: RoadOption) -> None:
    lt = world.lanes
    p, c, s = _connector(world, turn, need)
    other = int(getattr(lt, need)[p])
    route = plan_route(world, _xy(world, other, 10.0), _xy(world, s, 20.0))
    _check_spacing(route)
    _check_consistent(world, route)
    assert c in route.lanes
    is_change = route.options == change
    assert is_change.any()
    assert not np.isin(route.options, [RoadOption.CHANGELANELEFT,
                                       RoadOption.CHANGELANERIGHT])[~is_change].any()
    assert np.all(lt.junction[route.lanes[is_change]] == -1)
    for j in world.junctions:
        assert not _inside(j.polygon, route.points[is_change]).any()
    # the transition moves towards the neighbour: right of `other` is positive lateral offset
    _xy0, h = lt.pose(np.full(is_change.sum(), other), np.zeros(is_change.sum()))
    pts = route.points[is_change]
    lane_end, _s, d_end = world.project(pts[-1], float(route.heading[is_change][-1]))
    assert lane_end == p and abs(d_end) < 0.5
    lat = np.array([-np.sin(h[0]), np.cos(h[0])])
    offs = (pts - _xy(world, other, 0.0)) @ lat
    assert (offs[-1] - offs[0]) * (1 if change == RoadOption.CHANGELANERIGHT else -1) > 2.5
    # the transition is smooth: heading never strays far from the lane's
    assert np.max(np.abs(wrap_angle(route.heading[is_change] - h[0]))) < np.deg2rad(15)


def test_same_lane_behind_goes_around(world: Map) -> None:
    lt = world.lanes
    lane = int(np.flatnonzero((lt.kind == LaneKind.DRIVING) & (lt.junction == -1))[0])
    route = plan_route(world, _xy(world, lane, 60.0), _xy(world, lane, 30.0))
    _check_spacing(route)
    assert route.length_m > 200.0
    assert route.lanes[0] == lane and route.lanes[-1] == lane


def test_random_route_deterministic(world: Map) -> None:
    a = random_route(world, np.random.default_rng(7), 300.0)
    b = random_route(world, np.random.default_rng(7), 300.0)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.options, b.options)
    assert a.length_m >= 300.0
    c = random_route(world, np.random.default_rng(8), 300.0)
    assert not (len(c) == len(a) and np.array_equal(c.points, a.points))


def test_random_routes_valid(world: Map) -> None:
    rng = np.random.default_rng(0)
    seen: set[int] = set()
    for _ in range(30):
        route = random_route(world, rng, 250.0)
        _check_spacing(route)
        _check_consistent(world, route)
        assert route.length_m >= 250.0
        assert world.lanes.junction[route.lanes[0]] == -1
        seen |= set(route.options.tolist())
    assert {RoadOption.LEFT, RoadOption.RIGHT, RoadOption.LANEFOLLOW} <= seen


def test_off_road_errors(world: Map) -> None:
    lt = world.lanes
    lane = int(np.flatnonzero(lt.kind == LaneKind.DRIVING)[0])
    ok = _xy(world, lane, 10.0)
    far = world.bounds[0] - 100.0
    with pytest.raises(ValueError, match="start point"):
        plan_route(world, far, ok)
    with pytest.raises(ValueError, match="goal point"):
        plan_route(world, ok, far)
    with pytest.raises(ValueError, match="not a driving lane"):
        planner_for(world).plan_lanes((int(np.flatnonzero(lt.kind != LaneKind.DRIVING)[0]), 0.0),
                                      (lane, 5.0))


def test_no_path_error(world: Map) -> None:
    lt = world.lanes
    lane = int(np.flatnonzero((lt.kind == LaneKind.DRIVING) & (lt.junction == -1))[0])
    planner = RoutePlanner(world)
    planner.succ = [[] for _ in planner.succ]  # cut every successor link
    planner.changes = [[] for _ in planner.changes]
    with pytest.raises(ValueError, match="no route"):
        planner.plan_lanes((lane, 50.0), (lane, 10.0))


def test_fast(world: Map) -> None:
    planner_for(world)
    rng = np.random.default_rng(3)
    lt = world.lanes
    cand = np.flatnonzero((lt.kind == LaneKind.DRIVING) & (lt.junction == -1))
    pairs = [(int(rng.choice(cand)), int(rng.choice(cand))) for _ in range(20)]
    t = time.perf_counter()
    for a, b in pairs:
        plan_route(world, _xy(world, a, 20.0), _xy(world, b, 20.0))
    per = (time.perf_counter() - t) / len(pairs)
    assert per < 0.05, per


def test_plan_through_waypoints(world: Map) -> None:
    full = random_route(world, np.random.default_rng(5), 400.0)
    idx = np.linspace(0, len(full) - 1, 5).astype(int)
    route = plan_route_through(world, full.points[idx], float(full.heading[0]))
    _check_spacing(route)
    _check_consistent(world, route)
    assert abs(route.length_m - full.length_m) < 5.0
    with pytest.raises(ValueError, match="two waypoints"):
        plan_route_through(world, full.points[:1])


@pytest.fixture(scope="module")
def curve_road() -> Map:
    """One curved three-lane one-way road (no junctions, no successors)."""
    b = MapBuilder("curve", 0, {})
    t = np.linspace(0.0, np.pi / 2, 60)
    b.add_road(np.stack([200 * np.sin(t), 200 - 200 * np.cos(t)], 1), 3, 0, 20.0)
    return b.finish()


def test_two_changes_in_one_section(curve_road: Map) -> None:
    lt = curve_road.lanes
    left = int(np.flatnonzero((lt.left == -1) & (lt.right >= 0))[0])
    right = int(lt.right[lt.right[left]])
    route = plan_route(curve_road, _xy(curve_road, left, 20.0), _xy(curve_road, right, 250.0))
    _check_spacing(route)
    _check_consistent(curve_road, route)
    assert list(dict.fromkeys(route.lanes.tolist())) == [left, int(lt.right[left]), right]
    assert (route.options == RoadOption.CHANGELANERIGHT).sum() >= 40
    assert not (route.options == RoadOption.CHANGELANELEFT).any()


def test_no_path_names_points(curve_road: Map) -> None:
    lane = int(np.flatnonzero(curve_road.lanes.left == -1)[0])
    with pytest.raises(ValueError, match=r"no route from start point \("):
        plan_route(curve_road, _xy(curve_road, lane, 100.0), _xy(curve_road, lane, 50.0))
    # a change squeezed into too little room is not possible either
    other = int(curve_road.lanes.right[lane])
    with pytest.raises(ValueError, match="no route"):
        plan_route(curve_road, _xy(curve_road, lane, 100.0), _xy(curve_road, other, 103.0))
