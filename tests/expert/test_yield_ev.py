"""Yielding to an emergency vehicle (expert.yield_ev): an emergency vehicle closing in from
behind on a multi-lane highway makes the expert move over to the free lane beside and let it
pass; with that lane taken the expert keeps its lane; the same seed drives the same path."""

from __future__ import annotations

import numpy as np

from expert.cot import PathClass
from expert.policy import Expert
from scenarios.criteria import CriteriaConfig, YieldEmergencyCriterion
from sim.route import planner_for
from sim.types import RoadOption
from sim.world import World
from tests.expert.helpers import Trace, drive, small_world
from tests.sim.helpers import row

EGO_MPS = 15.0  # the ego's start speed, below the limit: the emergency vehicle closes in
EV_BEHIND_M = 45.0
SLOW_AHEAD_M, SLOW_MPS = 50.0, 16.0  # a slower car ahead on the lane beside (no-block scene)
LEAD_AHEAD_M = 30.0  # the blocked scene's car ahead of the ego on its lane


def _edge_lane(w: World) -> int:
    """The longest lane of the highway with a lane on its right, none on its left, and a
    successor lane of that kind too."""
    lt = w.map.lanes

    def edge(i: int) -> bool:
        return i >= 0 and lt.junction[i] < 0 and lt.left[i] < 0 and lt.right[i] >= 0

    ok = [i for i in range(len(lt)) if edge(i) and edge(int(lt.successors[i, 0]))]
    return max(ok, key=lambda i: float(lt.length[i]))


def _scene(blocked: bool, seed: int = 0) -> tuple[World, Expert, int, int, list[int]]:
    """The ego at EGO_MPS on an edge lane of the highway (about 900 m of route along it and
    its successor), an emergency vehicle EV_BEHIND_M behind it at the limit. `blocked`: a car
    alongside the ego on the lane beside and one LEAD_AHEAD_M ahead of it, both at the ego's
    speed; else a slower car
    SLOW_AHEAD_M ahead there (the ego follows it once moved over, so the emergency vehicle
    gets by). Returns the world, the expert, the ego's lane, the lane beside and the ids of
    [emergency vehicle, the other car]."""
    w = small_world("highway")
    lt = w.map.lanes
    lane = _edge_lane(w)
    beside = int(lt.right[lane])
    nxt = int(lt.successors[lane, 0])
    start = float(lt.length[lane]) - 600.0
    route = planner_for(w.map).plan_lanes((lane, start), (nxt, 300.0))
    w.reset(seed, route.points[0], float(route.heading[0]), EGO_MPS, route=route)
    limit = float(lt.speed_limit[lane])
    ids = [w.traffic.place([lane, nxt], start - EV_BEHIND_M, limit, v_des=1.3 * limit, role=2,
                           length=5.5, width=2.1)]
    if blocked:  # a car alongside and one ahead of the ego, both at the ego's speed
        ids.append(w.traffic.place([beside], start, EGO_MPS, v_des=EGO_MPS))
        ids.append(w.traffic.place([lane], start + LEAD_AHEAD_M, EGO_MPS, v_des=EGO_MPS))
    else:
        ids.append(w.traffic.place([beside], start + SLOW_AHEAD_M, SLOW_MPS, v_des=SLOW_MPS))
    return w, Expert(w.map, route), lane, beside, ids


def _drive_judged(w: World, expert: Expert, steps: int
                  ) -> tuple[Trace, YieldEmergencyCriterion]:
    """Drive up to `steps` steps (or to the route's end) with the yield criterion watching."""
    crit = YieldEmergencyCriterion(CriteriaConfig())
    tr = drive(w, expert, steps, on_step=lambda k, world, cot: crit.update(world, []))
    return tr, crit


def _ahead_of_ego(w: World, aid: int) -> float:
    """How far (m) actor `aid`'s centre is ahead of the ego's along the ego's heading."""
    tr = w.traffic
    r = row(tr, aid)
    rel = tr.xy[r] - w.ego.xy
    return float(rel[0] * np.cos(w.ego.heading) + rel[1] * np.sin(w.ego.heading))


def test_moves_over_for_the_emergency_vehicle_and_lets_it_pass() -> None:
    w, expert, lane, beside, (ev, _slow) = _scene(blocked=False)
    tr, crit = _drive_judged(w, expert, 800)  # 40 s
    assert beside in tr.lane, "never moved over"
    assert not crit.infractions
    assert _ahead_of_ego(w, ev) > 10.0, "the emergency vehicle did not pass"
    assert not tr.ego_events()
    # the CoT says so: a lane change, with the lane change's commands
    paths = [c.path_class for c in tr.cots]
    assert PathClass.LANE_CHANGE in paths
    assert {RoadOption.CHANGELANERIGHT, RoadOption.CHANGELANELEFT} & {c.command for c in tr.cots}
    # the planned waypoints are the path driven (the agent learns them): those planned during
    # the lane change lie on the ego's track afterwards
    k0 = paths.index(PathClass.LANE_CHANGE)
    driven = np.array(tr.xy)
    for k in (k0 + 1, k0 + 10, k0 + 20):
        xy, h = tr.xy[k - 1], tr.heading[k - 1]  # the CoT of step k: planned from this pose
        x, y = tr.cots[k].waypoints.T  # ego frame, y right
        world = xy + np.stack([x * np.cos(h) - y * np.sin(h), x * np.sin(h) + y * np.cos(h)], 1)
        off_track = np.hypot(*(world[:, None] - driven[None]).transpose(2, 0, 1)).min(axis=1)
        assert off_track.max() < 0.6, (k, off_track)
    # it went back to its lane once the vehicle had passed
    assert expert.yielder.side == 0 and expert.view is expert.route_view
    assert tr.lane[-1] == int(expert.route_view.route.lanes[expert.view.i])
    assert lane in tr.lane[tr.lane.index(beside):]


def test_keeps_its_lane_when_the_lane_beside_is_taken() -> None:
    w, expert, lane, beside, (ev, car, _lead) = _scene(blocked=True)
    alongside: list[float] = []
    wanted = 0  # steps on which the emergency vehicle was one to make way for
    tr = Trace()
    for _ in range(160):  # 8 s with the car alongside and the emergency vehicle closing in
        tr = drive(w, expert, 1, tr)
        alongside.append(abs(_ahead_of_ego(w, car)))
        wanted += expert.yielder.closing_in(w.actors(), 1.75, w.config.ego.length_m / 2) >= 0
    assert max(alongside) < 5.0  # the car stayed alongside: the lane beside was taken
    assert wanted > 20 and -_ahead_of_ego(w, ev) < 30.0  # the emergency vehicle came up behind
    assert beside not in tr.lane and set(tr.lane) == {lane} and expert.yielder.side == 0
    assert PathClass.LANE_CHANGE not in {c.path_class for c in tr.cots}
    assert not tr.ego_events()


def test_same_seed_same_path() -> None:
    runs = []
    for _ in range(2):
        w, expert, *_ = _scene(blocked=False, seed=3)
        tr = drive(w, expert, 300)
        runs.append(np.array(tr.xy))
    assert np.array_equal(runs[0], runs[1])
