"""Metrics against hand-computed leaderboard scores; results.json schema; the summary."""

from __future__ import annotations

import copy
import json

import pytest

from scenarios.criteria import (
    COLLISION_LAYOUT,
    COLLISION_PEDESTRIAN,
    COLLISION_VEHICLE,
    INFRACTION_KINDS,
    MIN_SPEED,
    OUTSIDE_ROUTE,
    RED_LIGHT,
    ROUTE_DEVIATION,
    SCENARIO_TIMEOUT,
    STOP_SIGN,
    VEHICLE_BLOCKED,
    YIELD_EMERGENCY,
    Infraction,
)
from scenarios.metrics import route_results, route_scores, summarize, validate_results


def inf(kind: str, value: float | None = None, t: float = 1.0) -> Infraction:
    return Infraction(kind, t, (1.0, 2.0), (3,), "x", value)


def test_pedestrian_red_light_and_20_pct_off_route():
    xs = [inf(COLLISION_PEDESTRIAN), inf(RED_LIGHT), inf(OUTSIDE_ROUTE, 20.0)]
    s = route_scores(xs, 60.0, completed=False)
    assert s["IS"] == pytest.approx(0.5 * 0.7 * 0.8)
    assert s["RC"] == 60.0
    assert s["DS"] == pytest.approx(60.0 * 0.28)
    assert s["penalties"][OUTSIDE_ROUTE] == pytest.approx(0.8)
    assert s["infraction_counts"][RED_LIGHT] == 1


def test_every_penalty_by_hand():
    xs = [inf(COLLISION_PEDESTRIAN), inf(COLLISION_VEHICLE), inf(COLLISION_VEHICLE),
          inf(COLLISION_LAYOUT), inf(RED_LIGHT), inf(STOP_SIGN), inf(SCENARIO_TIMEOUT),
          inf(YIELD_EMERGENCY), inf(MIN_SPEED, 50.0), inf(MIN_SPEED, 80.0),
          inf(ROUTE_DEVIATION), inf(VEHICLE_BLOCKED)]
    expect = (0.5 * 0.6 * 0.6 * 0.65 * 0.7 * 0.8 * 0.7 * 0.7 * (1 - 0.3 * 0.5)
              * (1 - 0.3 * 0.2))
    s = route_scores(xs, 42.0, completed=False)
    assert s["IS"] == pytest.approx(expect)
    assert s["DS"] == pytest.approx(42.0 * expect)
    assert s["penalties"][COLLISION_VEHICLE] == pytest.approx(0.36)
    assert s["penalties"][ROUTE_DEVIATION] == 1.0 and s["penalties"][VEHICLE_BLOCKED] == 1.0


def test_completed_route_scores_rc_100_and_clean_route_ds_100():
    assert route_scores([], 99.5, completed=True)["DS"] == 100.0
    assert route_scores([], 37.5, completed=False)["DS"] == 37.5


def _results(route_id: str, xs, rc: float, termination: str, km: float) -> dict:
    return route_results(route_id, "urban:0", 0, "expert", xs, rc, termination, 100.0, 1.0,
                         2000, 1000.0 * km, 1000.0 * km)


def test_results_schema_and_summary():
    a = _results("0", [inf(COLLISION_VEHICLE), inf(RED_LIGHT, t=2.0)], 100.0, "completed", 0.5)
    b = _results("1", [inf(COLLISION_VEHICLE)], 40.0, "vehicle_blocked", 1.5)
    for r in (a, b):
        validate_results(r)
        validate_results(json.loads(json.dumps(r)))
    assert a["scores"]["DS"] == pytest.approx(100 * 0.6 * 0.7)
    assert a["infractions_per_km"][COLLISION_VEHICLE] == pytest.approx(2.0)
    assert a["infractions"][1] == {"kind": RED_LIGHT, "t_s": 2.0, "xy": [1.0, 2.0],
                                   "actors": [3], "detail": "x", "value": None}
    s = summarize([a, b])
    assert s["n_routes"] == 2
    assert s["DS"] == pytest.approx((42.0 + 40.0 * 0.6) / 2)
    assert s["RC"] == pytest.approx(70.0)
    assert s["km_driven"] == pytest.approx(2.0)
    assert s["infraction_counts"][COLLISION_VEHICLE] == 2
    assert s["infractions_per_km"][COLLISION_VEHICLE] == pytest.approx(1.0)
    assert s["infractions_per_km"][RED_LIGHT] == pytest.approx(0.5)
    assert s["terminations"] == {"completed": 1, "vehicle_blocked": 1}
    assert set(s["infraction_counts"]) == set(INFRACTION_KINDS)


@pytest.mark.parametrize("breakage", [
    lambda r: r.pop("scores"),
    lambda r: r.update(termination="exploded"),
    lambda r: r["scores"].update(IS=1.5),
    lambda r: r["infractions"][0].update(kind="speeding"),
    lambda r: r["infractions"][0].pop("t_s"),
    lambda r: r.update(seed="0"),
    lambda r: r.update(extra=1),
    lambda r: r["infraction_counts"].update(red_light=5),
    lambda r: r.update(scenarios_left_out=[{"name": "x", "type": "ParkingExit"}]),
    lambda r: r.update(driver_stats={"creep": -1}),
    lambda r: r.update(driver_stats={"creep": 1.5}),
])
def test_schema_violations_are_reported(breakage):
    r = _results("0", [inf(COLLISION_VEHICLE)], 50.0, "route_dev", 1.0)
    bad = copy.deepcopy(r)
    breakage(bad)
    with pytest.raises(ValueError, match="results"):
        validate_results(bad)
