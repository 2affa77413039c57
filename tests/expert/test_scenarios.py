"""Closed-loop scenarios, each a small world driven by the expert: red light, stop sign,
pedestrian stepping out, following a slower car, cautious turns, highway speed, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from expert.cot import AheadDecision, CollisionActor, FinalDecision
from expert.policy import Expert
from sim.route import plan_route, random_route
from sim.types import ActorKind, LaneKind, LightState, RoadOption
from tests.expert.helpers import (
    drive,
    lane_pose,
    route_through,
    small_world,
    switches,
)
from tests.sim.helpers import place

TURNS = (RoadOption.LEFT, RoadOption.RIGHT)


def front_xy_at(w, xy: np.ndarray, heading: float) -> np.ndarray:
    """The front bumper point (2,) of the ego at centre `xy` facing `heading`."""
    return xy + w.config.ego.length_m / 2 * np.array([np.cos(heading), np.sin(heading)])


def _along(m, lane: int, s: float, xy: np.ndarray) -> float:
    """Signed distance (m) of `xy` ahead of the point at arc length `s` on `lane`."""
    p, h = lane_pose(m, lane, s)
    return float(np.dot(xy - p, [np.cos(h), np.sin(h)]))


@pytest.mark.parametrize("turn", [RoadOption.STRAIGHT, RoadOption.LEFT])
def test_red_light_stops_before_line_then_goes_on_green(turn: RoadOption) -> None:
    w = small_world("urban")
    m, lt = w.map, w.map.lanes
    entry = next(i for i in range(len(lt)) if lt.light[i] >= 0)
    lid = int(lt.light[entry])
    light = m.lights[lid]
    route, conn = route_through(m, entry, turn, before_m=70.0)
    w.reset(0, route.points[0], float(route.heading[0]))
    w.signals.force([lid], LightState.RED)
    expert = Expert(m, route)
    tr = drive(w, expert, 400)  # 20 s of red
    past_line = [_along(m, entry, light.stop_s, front_xy_at(w, xy, h))
                 for xy, h in zip(tr.xy, tr.heading, strict=True)]
    assert max(past_line) < 0.0, "front bumper crossed the stop line on red"
    assert tr.speed[-1] < 0.1 and max(tr.speed[-40:]) < 0.1  # standing for the last 2 s
    assert -8.0 < past_line[-1] < 0.0  # standing close to the line, not far back
    assert all(c.light_hazard for c in tr.cots[-40:])
    assert tr.cots[-1].light_state == LightState.RED
    assert tr.cots[-1].final_decision == FinalDecision.BRAKE
    assert conn not in tr.lane
    w.signals.force([lid], LightState.GREEN)
    tr = drive(w, expert, 600, tr)
    assert conn in tr.lane[400:], "did not enter the junction on green"
    assert expert.view.i >= len(route) - 3
    assert not tr.ego_events()


def _stop_sign_entries(n: int = 3) -> list[int]:
    lt = small_world("urban").map.lanes
    return [i for i in range(len(lt)) if lt.stop_sign[i] >= 0][:n]


@pytest.mark.parametrize("entry", _stop_sign_entries())
def test_stop_sign_full_stop_then_proceeds(entry: int) -> None:
    w = small_world("urban")
    m, lt = w.map, w.map.lanes
    sign = m.stop_signs[int(lt.stop_sign[entry])]
    turns = [RoadOption(int(lt.turn[c])) for c in lt.successors[entry] if c >= 0]
    turn = RoadOption.STRAIGHT if RoadOption.STRAIGHT in turns else turns[0]
    route, conn = route_through(m, entry, turn, before_m=60.0)
    w.reset(0, route.points[0], float(route.heading[0]))
    expert = Expert(m, route)
    tr = drive(w, expert, 800)
    lanes = np.array(tr.lane)
    assert (lanes == conn).any(), "never entered the junction"
    k_in = int(np.argmax(lanes == conn))
    to_line = np.array([-_along(m, entry, sign.stop_s, front_xy_at(w, xy, h))
                        for xy, h in zip(tr.xy[:k_in], tr.heading[:k_in], strict=True)])
    speed = np.array(tr.speed[:k_in])
    stopped = (speed < 0.1) & (to_line < 8.0) & (to_line > -1.0)
    assert stopped.any(), f"no full stop near the line (min speed {speed.min():.2f} m/s)"
    assert any(c.stop_sign_hazard for c in tr.cots[:k_in])
    assert expert.view.i >= len(route) - 3, "did not proceed after the stop"
    assert max(tr.speed[k_in:]) > 3.0
    assert not tr.ego_events()


def _straight_lane(m, min_len: float = 85.0, limit_kmh: float | None = None) -> int:
    lt = m.lanes
    return next(i for i in range(len(lt)) if lt.kind[i] == LaneKind.DRIVING
                and lt.junction[i] < 0 and lt.length[i] > min_len
                and (limit_kmh is None or round(lt.speed_limit[i] * 3.6) == limit_kmh))


@pytest.mark.parametrize(("ahead_m", "walk_mps", "side"), [
    (15.0, 1.5, 1.0), (20.0, 2.0, -1.0), (25.0, 1.5, -1.0), (20.0, 1.8, 1.0)])
def test_pedestrian_stepping_out_brakes_without_collision(ahead_m: float, walk_mps: float,
                                                          side: float) -> None:
    w = small_world("urban")
    m, lt = w.map, w.map.lanes
    lane = _straight_lane(m)
    limit = float(lt.speed_limit[lane])
    s0 = 8.0
    start, h = lane_pose(m, lane, s0)
    goal, _ = lane_pose(m, lane, float(lt.length[lane]) - 2.0)
    route = plan_route(m, start, goal, h)
    w.reset(0, start, h, ego_speed=limit)
    c, ch = lane_pose(m, lane, s0 + w.config.ego.length_m / 2 + ahead_m)
    right = np.array([-np.sin(ch), np.cos(ch)]) * side
    pid = w.script_crossing(ActorKind.PEDESTRIAN, c + 4.0 * right, c - 4.0 * right, walk_mps)
    expert = Expert(m, route)
    tr = drive(w, expert, 200)
    hazard = [k for k, cot in enumerate(tr.cots) if cot.collision_hazard
              and cot.collision_actor == CollisionActor.PEDESTRIAN
              and cot.collision_actor_id == pid]
    assert hazard, "the pedestrian never became a collision hazard"
    assert tr.cots[hazard[0]].final_decision == FinalDecision.BRAKE
    assert min(tr.speed) < 0.5 * limit  # it really braked
    assert not [e for e in tr.ego_events() if pid in (e.id_a, e.id_b)]
    assert not tr.ego_events()


@pytest.mark.parametrize(("lead_mps", "gap_m"), [(5.0, 40.0), (8.0, 40.0), (5.0, 25.0)])
def test_following_slower_car(lead_mps: float, gap_m: float) -> None:
    """Ego at the limit (80 km/h, rural) behind a car at `lead_mps`: it slows down, follows at
    a positive gap, never collides, and the ahead decision switches only a few times in 30 s."""
    w = small_world("rural")
    m, lt = w.map, w.map.lanes
    lane = max((i for i in range(len(lt)) if lt.kind[i] == LaneKind.DRIVING
                and lt.junction[i] < 0), key=lambda i: lt.length[i])
    limit = float(lt.speed_limit[lane])
    start, h = lane_pose(m, lane, 5.0)
    goal, _ = lane_pose(m, lane, float(lt.length[lane]) - 2.0)
    route = plan_route(m, start, goal, h)
    w.reset(0, start, h, ego_speed=limit)
    length = 4.6
    place(w.traffic, [lane], 5.0 + w.config.ego.length_m / 2 + gap_m + length / 2, lead_mps,
          v_des=lead_mps, length=length)
    expert = Expert(m, route)
    tr = drive(w, expert, 600)
    assert len(tr.cots) == 600
    assert all(c.ahead_exists for c in tr.cots[100:])
    decisions = [c.ahead_decision if c.ahead_exists else None for c in tr.cots]
    assert AheadDecision.FOLLOW_AHEAD in decisions
    assert {AheadDecision.SLOW_DOWN, AheadDecision.BRAKE} & set(decisions)  # it slowed first
    gaps = [c.ahead_distance_m for c in tr.cots if c.ahead_exists]
    assert min(gaps) > 2.0
    assert not tr.ego_events()
    assert abs(tr.speed[-1] - lead_mps) < 0.5  # settled on the leader's speed
    assert switches(decisions) <= 6


def _turn_routes() -> list[tuple[int, RoadOption]]:
    """(entry lane, turn) for a 30 km/h and a 50 km/h approach to a signalized junction, and
    for a priority junction."""
    m = small_world("urban").map
    lt = m.lanes
    out = []
    for limit in (30, 50):
        for turn in TURNS:
            e = next(i for i in range(len(lt)) if lt.light[i] >= 0
                     and round(lt.speed_limit[i] * 3.6) == limit
                     and any(c >= 0 and lt.turn[c] == turn for c in lt.successors[i]))
            out.append((e, turn))
    return out


@pytest.mark.parametrize(("entry", "turn"), _turn_routes(),
                         ids=lambda x: getattr(x, "name", str(x)))
def test_cautious_turn_in_junction(entry: int, turn: RoadOption) -> None:
    """Lights green: while in the junction with a turn command the ego stays <= 30 km/h (32
    with tolerance) and decides CAUTIOUS_TURN or something slower."""
    w = small_world("urban")
    m = w.map
    route, _conn = route_through(m, entry, turn, before_m=80.0)
    w.reset(0, route.points[0], float(route.heading[0]))
    w.signals.force(np.arange(len(m.lights)), LightState.GREEN)
    expert = Expert(m, route)
    tr = drive(w, expert, 800)
    assert expert.view.i >= len(route) - 3
    turning = [(c, v) for c, v in zip(tr.cots, tr.speed, strict=True)
               if c.junction and c.command in TURNS]
    assert len(turning) > 5
    slower = {FinalDecision.CAUTIOUS_TURN, FinalDecision.SLOW_APPROACH, FinalDecision.SLOW_DOWN,
              FinalDecision.BRAKE, FinalDecision.FOLLOW_AHEAD}
    assert all(c.final_decision in slower and c.target_speed_kmh <= 30.0 for c, _ in turning)
    vmax = max(v for _, v in turning) * 3.6
    assert vmax <= 32.0, f"{vmax:.1f} km/h inside the junction while turning"
    assert not tr.ego_events()


def test_highway_drives_at_the_limit() -> None:
    w = small_world("highway", vehicles=6)
    rng = np.random.default_rng(0)
    route = random_route(w.map, rng, 600.0)
    w.reset(0, route.points[0], float(route.heading[0]))
    expert = Expert(w.map, route)
    tr = drive(w, expert, 800)
    kmh = np.array(tr.speed) * 3.6
    limit = np.array([c.speed_limit_kmh for c in tr.cots])
    assert kmh.max() > 60.0
    assert (kmh >= 0.9 * limit).any()
    assert kmh.max() <= limit.max() * 1.03
    assert not tr.ego_events()


def _decisions(seed: int) -> list[int]:
    w = small_world("urban", vehicles=15, pedestrians=8)
    route = random_route(w.map, np.random.default_rng(seed), 200.0)
    w.reset(seed, route.points[0], float(route.heading[0]))
    tr = drive(w, Expert(w.map, route), 500)
    return [int(c.final_decision) for c in tr.cots]


def test_same_seed_same_decisions() -> None:
    a, b = _decisions(3), _decisions(3)
    assert a == b
    assert len(set(a)) >= 2  # something happened
