"""The paper's named quantities at its own examples and at the switch points."""

from __future__ import annotations

import pytest

from expert.config import ExpertConfig
from expert.formulas import collision_horizon_frames, first_waypoint_distance_m, safety_distance_m


def test_safety_distance_paper_example() -> None:
    """72 km/h: (20 m/s)^2 / (2 * 5 m/s^2) - 4 = 36 m."""
    assert safety_distance_m(72.0) == pytest.approx(36.0)


@pytest.mark.parametrize("kmh", [0.0, 10.0, 29.9])
def test_safety_distance_low_speed(kmh: float) -> None:
    assert safety_distance_m(kmh) == pytest.approx(3.0)


def test_safety_distance_grows_above_30() -> None:
    v = 30.0 / 3.6
    assert safety_distance_m(30.0) == pytest.approx(v * v / 10.0 - 4.0)
    assert safety_distance_m(100.0) > safety_distance_m(72.0) > safety_distance_m(50.0)


def test_first_waypoint_paper_example() -> None:
    """72 km/h: 0.5 * 20 + 2 = 12 m."""
    assert first_waypoint_distance_m(72.0) == pytest.approx(12.0)


@pytest.mark.parametrize("kmh", [0.0, 5.0, 19.9])
def test_first_waypoint_low_speed(kmh: float) -> None:
    assert first_waypoint_distance_m(kmh) == pytest.approx(4.0)


def test_first_waypoint_above_20() -> None:
    assert first_waypoint_distance_m(20.0) == pytest.approx(0.5 * 20.0 / 3.6 + 2.0)
    assert first_waypoint_distance_m(36.0) == pytest.approx(7.0)


@pytest.mark.parametrize(("kmh", "frames"), [(0.0, 40), (50.0, 40), (79.9, 40), (80.0, 60),
                                             (120.0, 60)])
def test_collision_horizon(kmh: float, frames: int) -> None:
    """2 s (40 frames at 20 Hz) below 80 km/h, 3 s (60) at and above."""
    assert collision_horizon_frames(kmh) == frames


def test_config_paper_constants() -> None:
    """The constants the paper states, as the config holds them."""
    c = ExpertConfig()
    assert c.fps == 20 and c.brake_max_mps2 == -5.0 and c.forecast_radius_m == 50.0
    assert (c.horizon_slow_frames, c.horizon_fast_frames) == (40, 60)
    assert (c.dangerous_after_frames, c.dangerous_distance_m) == (5, 3.0)
    assert (c.n_waypoints, c.waypoint_spacing_m, c.cautious_turn_kmh) == (10, 1.0, 30.0)
    assert (c.lon.kp, c.lon.ki, c.lon.kd, c.lon.buffer) == (0.3, 0.05, 0.0, 20)
    assert (c.lat.kp, c.lat.ki, c.lat.kd, c.lat.buffer) == (0.8, 0.3, 0.0, 10)
    assert (c.ahead.distance_mode_m, c.ahead.distance_mode_close_m,
            c.ahead.distance_mode_dv_mps, c.ahead.near_static_kmh,
            c.ahead.near_static_target_kmh) == (5.0, 10.0, 3.0, 5.0, 10.0)
