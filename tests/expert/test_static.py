"""The expert and the map's static props (collision forecast) and an ego placed behind its
route's start (the lead-in): small urban worlds, props added to the expert's view of the map."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from expert.config import ExpertConfig
from expert.cot import CollisionActor, CoT
from expert.policy import Expert
from expert.route_view import RouteView
from sim.collisions import static_id
from sim.map import Map, PropKind, Props
from sim.route import plan_route
from sim.types import LaneKind
from tests.expert.helpers import drive, lane_pose, small_world


def _long_lane(m: Map) -> int:
    """The longest driving lane outside junctions."""
    lt = m.lanes
    ok = (lt.kind == LaneKind.DRIVING) & (lt.junction < 0)
    return int(np.flatnonzero(ok)[np.argmax(lt.length[ok])])


def _with_prop(m: Map, kind: int, xy: np.ndarray, yaw: float,
               size: tuple[float, float, float]) -> tuple[Map, int]:
    """`m` with one more prop; returns the map and the prop's index."""
    p = m.props
    props = Props(np.append(p.kind, kind), np.vstack([p.center, xy]),
                  np.vstack([p.size, size]), np.append(p.yaw, yaw))
    return replace(m, props=props), len(p)


@pytest.mark.parametrize(("kind", "size", "expected"), [
    (PropKind.PARKED_CAR, (4.6, 1.9, 1.5), CollisionActor.VEHICLE),
    (PropKind.POLE, (0.4, 0.4, 4.0), CollisionActor.STATIC)])
def test_stops_short_of_a_static_prop_on_its_lane(kind: int, size: tuple[float, float, float],
                                                  expected: CollisionActor) -> None:
    w = small_world("urban")
    lane = _long_lane(w.map)
    start, h = lane_pose(w.map, lane, 5.0)
    goal, _ = lane_pose(w.map, lane, float(w.map.lanes.length[lane]) - 3.0)
    route = plan_route(w.map, start, goal, h)
    prop_s = 45.0
    prop_xy, prop_h = lane_pose(w.map, lane, 5.0 + prop_s)
    seen, idx = _with_prop(w.map, kind, prop_xy, prop_h, size)
    w.reset(0, route.points[0], float(route.heading[0]))
    expert = Expert(seen, route)
    tr = drive(w, expert, 400)
    # its front never reaches the prop and it comes to a stop before it
    view = RouteView(route)
    fronts = [float(np.dot(xy - start, [np.cos(h), np.sin(h)])) + w.config.ego.length_m / 2
              for xy in tr.xy]
    assert max(fronts) < prop_s - size[0] / 2
    assert tr.speed[-1] < 0.1 and max(tr.speed) > 5.0
    hits = {(c.collision_actor, c.collision_actor_id) for c in tr.cots if c.collision_hazard}
    assert hits == {(expected, static_id(idx))}
    assert view.length > prop_s  # the route runs on past the prop: only the prop stopped it


def test_ego_behind_the_route_start_merges_onto_its_lane() -> None:
    """An ego parked 3 m beside the lane and 15 m before the route's first point (a parking
    spot, as ParkingExit places it; the map's parked cars near it left out) is planned onto
    the lane where it stands: it is on the lane within 12 m of driving, well before the
    route's first point."""
    w = small_world("urban")
    lane = _long_lane(w.map)
    start, h = lane_pose(w.map, lane, 25.0)
    goal, _ = lane_pose(w.map, lane, 70.0)
    route = plan_route(w.map, start, goal, h)
    fwd, right = np.array([np.cos(h), np.sin(h)]), np.array([-np.sin(h), np.cos(h)])
    parked = start - 15.0 * fwd + 3.0 * right
    p = w.map.props
    keep = np.hypot(*(p.center - parked).T) > 30.0
    clear = replace(w.map, props=Props(p.kind[keep], p.center[keep], p.size[keep], p.yaw[keep]))

    def offsets(config: ExpertConfig) -> tuple[list[float], CoT]:
        w.reset(0, parked, h)
        tr = drive(w, Expert(clear, route, config), 80)
        # lateral offset (m) from the lane line once the ego has driven 12 m
        done = [np.dot(xy - parked, fwd) for xy in tr.xy]
        return [abs(float(np.dot(xy - start, right))) for xy, d in zip(tr.xy, done, strict=True)
                if d > 12.0], tr.cots[0]

    merged, first = offsets(ExpertConfig())
    assert merged[0] < 0.5
    assert offsets(ExpertConfig(lead_in_m=0.0))[0][0] > 1.0  # aiming at the route's first point
    # the near route point says "the lane is 3 m to the side" where the far one barely does
    assert first.near_point[0] == pytest.approx(5.0, abs=0.5)
    assert abs(first.near_point[1]) == pytest.approx(3.0, abs=0.3)
    assert abs(first.target_point[1] / first.target_point[0]) < 0.15
