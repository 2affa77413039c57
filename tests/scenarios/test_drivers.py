"""The IDM baseline driver: car following by IDM, bend speeds, and what it does not handle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scenarios.criteria import COMPLETED, RED_LIGHT
from scenarios.drivers import IDMConfig, IDMDriver, idm_accel
from scenarios.runner import make_driver, run_route
from sim.types import RoadOption
from sim.world import get_map
from tests.scenarios.criteria_helpers import (
    AllRed,
    ParkedCarAhead,
    config,
    route_through,
    short_route,
)

CFG = IDMConfig()


def test_idm_accel():
    assert idm_accel(CFG, 0.0, 10.0, math.inf, 0.0) == pytest.approx(CFG.accel_mps2)
    assert idm_accel(CFG, 10.0, 10.0, math.inf, 0.0) == pytest.approx(0.0)
    assert idm_accel(CFG, 12.0, 10.0, math.inf, 0.0) < 0.0
    # closing in on a stopped leader brakes harder the closer it is
    far, near = (idm_accel(CFG, 10.0, 14.0, g, 0.0) for g in (60.0, 20.0))
    assert near < far < CFG.accel_mps2 and near < -CFG.comfort_decel_mps2
    # equal speeds at the equilibrium gap: no acceleration beyond the free-road term
    v = 10.0
    gap = (CFG.min_gap_m + v * CFG.headway_s) / math.sqrt(1 - (v / 30.0) ** 4)
    assert idm_accel(CFG, v, 30.0, gap, v) == pytest.approx(0.0, abs=1e-9)


def test_idm_stops_behind_a_standing_car_without_touching_it():
    route = short_route()
    parked = ParkedCarAhead(60)
    speeds = []
    res = run_route(config(), route, make_driver("idm"), 0, scenarios=[parked], max_s=40.0,
                    on_step=lambda w, d, s, c: speeds.append(w.ego.speed))
    assert not res.infractions
    assert max(speeds) > 5.0 and speeds[-1] < 0.05  # drove off, then stopped
    driven = res.results["km_driven"] * 1000
    assert 60 - 4.9 - CFG.min_gap_m - 3.0 < driven < 60 - 4.9  # stopped a few metres short


def test_idm_completes_an_empty_route():
    res = run_route(config(), short_route(), IDMDriver(), 0)
    assert res.termination == COMPLETED and not res.infractions


def test_idm_slows_down_for_bends():
    for seed in range(40):
        route = short_route("urban", seed, 150.0)
        turns = np.isin(route.options, [int(RoadOption.LEFT), int(RoadOption.RIGHT)])
        if turns[:100].any():
            break
    else:
        pytest.skip("no turning route")
    lat = []
    run_route(config(), route, IDMDriver(), 0, max_s=40.0,
              on_step=lambda w, d, s, c: lat.append(abs(w.ego.speed * w.ego.yaw_rate)))
    assert max(lat) < 1.5 * CFG.lateral_accel_mps2  # 14 m/s^2 without the bend cap


def test_idm_runs_red_lights_it_is_the_naive_baseline():
    route = route_through(get_map(config()), "light")
    res = run_route(config(), route, IDMDriver(), 0, scenarios=[AllRed()], max_s=30.0)
    assert [x.kind for x in res.infractions].count(RED_LIGHT) == 1
