"""Tests for sim.ego: the documented throttle / brake / steer mapping of the kinematic bicycle."""

from __future__ import annotations

import math

import pytest

from sim.config import DT
from sim.ego import EgoConfig, EgoState, ego_step

CFG = EgoConfig()


def _run(st: EgoState, throttle: float, steer: float, brake: float, steps: int
         ) -> list[EgoState]:
    """States after each of `steps` steps of constant controls."""
    out = []
    for _ in range(steps):
        st = ego_step(CFG, st, throttle, steer, brake, DT)
        out.append(st)
    return out


def test_full_brake_from_20_mps_decelerates_5_to_8_mps2() -> None:
    """Full brake from 20 m/s: mean deceleration over the stop lies in [5, 8] m/s^2."""
    states = _run(EgoState(speed=20.0), 0.0, 0.0, 1.0, 200)
    stop = next(k for k, s in enumerate(states) if s.speed == 0.0)
    decel = 20.0 / ((stop + 1) * DT)
    assert 5.0 <= decel <= 8.0, decel
    assert 5.0 <= -states[0].accel <= 8.0, states[0].accel
    assert all(s.speed == 0.0 for s in states[stop:])


def test_full_throttle_from_standstill_about_3_mps2() -> None:
    """Full throttle from rest: ~3 m/s^2 over the first second."""
    states = _run(EgoState(), 1.0, 0.0, 0.0, 20)
    assert 2.5 <= states[0].accel <= 3.5, states[0].accel
    mean = states[-1].speed / (20 * DT)
    assert 2.5 <= mean <= 3.5, mean


def test_top_speed_exceeds_130_kmh() -> None:
    """Full throttle for 120 s: the top speed exceeds 130 km/h and stays plausible (< 200)."""
    st = EgoState()
    for _ in range(int(120 / DT)):
        st = ego_step(CFG, st, 1.0, 0.0, 0.0, DT)
    kmh = st.speed * 3.6
    assert 130.0 < kmh < 200.0, kmh


def test_speed_never_negative() -> None:
    """Braking at rest, braking to a stop and throttle plus full brake never give v < 0."""
    for start, throttle, brake in ((0.0, 0.0, 1.0), (3.0, 0.0, 1.0), (1.0, 1.0, 1.0),
                                   (0.0, 0.0, 0.0), (0.2, 0.0, 0.3)):
        states = _run(EgoState(speed=start), throttle, 0.3, brake, 100)
        assert min(s.speed for s in states) >= 0.0
    st = ego_step(CFG, EgoState(speed=0.0), 0.0, 0.0, 1.0, DT)
    assert st.speed == 0.0 and (st.x, st.y) == (0.0, 0.0)


@pytest.mark.parametrize("heading", [0.0, 1.0, -2.5])
def test_positive_steer_turns_right(heading: float) -> None:
    """Positive steer: heading increases (right turn, geometry.py's frame); the ego moves to
    the right of travel, i.e. along lateral(h) = (-sin h, cos h)."""
    start = EgoState(heading=heading, speed=8.0)
    for steer, sign in ((0.5, 1.0), (-0.5, -1.0)):
        st = _run(start, 0.0, steer, 0.0, 10)[-1]
        dh = (st.heading - heading + math.pi) % (2 * math.pi) - math.pi
        assert sign * dh > 0.05, (steer, dh)
        right = -st.x * math.sin(heading) + st.y * math.cos(heading)
        assert sign * right > 0.0, (steer, right)
        assert sign * st.yaw_rate > 0.0


def test_straight_keeps_heading() -> None:
    st = _run(EgoState(heading=0.7, speed=10.0), 0.5, 0.0, 0.0, 40)[-1]
    assert st.heading == pytest.approx(0.7)
    assert math.atan2(st.y, st.x) == pytest.approx(0.7)


@pytest.mark.parametrize("steer", [1.0, -1.0])
def test_turning_radius_at_full_steer(steer: float) -> None:
    """At low speed, a full-lock circle has a radius of 4..9 m (from the yaw rate and from the
    swept circle's diameter)."""
    st = EgoState(speed=3.0)
    pts = [(st.x, st.y)]
    for _ in range(400):
        st = ego_step(CFG, st, 0.0, steer, 0.0, DT)
        st.speed = 3.0  # hold the speed (rolling resistance would slow it)
        pts.append((st.x, st.y))
    radius = 3.0 / abs(st.yaw_rate)
    assert 4.0 <= radius <= 9.0, radius
    diameter = max(math.dist(pts[0], p) for p in pts)
    assert 8.0 <= diameter <= 18.0, diameter
    assert diameter / 2 == pytest.approx(radius, rel=0.05)


def test_controls_are_clipped() -> None:
    """Out-of-range controls act like their clipped values."""
    base = EgoState(x=1.0, y=2.0, heading=0.3, speed=5.0)
    pairs = [((2.0, 3.0, 0.0), (1.0, 1.0, 0.0)), ((-1.0, -4.0, 5.0), (0.0, -1.0, 1.0)),
             ((0.5, 0.2, -2.0), (0.5, 0.2, 0.0))]
    for raw, clipped in pairs:
        assert ego_step(CFG, base, *raw, DT) == ego_step(CFG, base, *clipped, DT)
    assert ego_step(CFG, base, 1.0, 0.0, 0.0, DT).accel <= CFG.accel_max_mps2
