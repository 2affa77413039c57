"""The paper's named quantities as functions of the ego speed (km/h)."""

from __future__ import annotations

from expert.config import ExpertConfig

DEFAULT = ExpertConfig()


def safety_distance_m(speed_kmh: float, cfg: ExpertConfig = DEFAULT) -> float:
    """Length of the safety box (m): 3 m below 30 km/h, else v^2 / (2 |a_brake_max|) - 4 with v
    in m/s (72 km/h -> 36 m)."""
    if speed_kmh < cfg.safety_low_speed_kmh:
        return cfg.safety_low_m
    v = speed_kmh / 3.6
    return v * v / (2.0 * abs(cfg.brake_max_mps2)) - cfg.safety_offset_m


def first_waypoint_distance_m(speed_kmh: float, cfg: ExpertConfig = DEFAULT) -> float:
    """Distance (m) of the first planned waypoint: 4 m below 20 km/h, else 0.5 * v + 2 with v in
    m/s (72 km/h -> 12 m)."""
    if speed_kmh < cfg.wpt_low_speed_kmh:
        return cfg.wpt_low_m
    return cfg.wpt_gain_s * speed_kmh / 3.6 + cfg.wpt_offset_m


def collision_horizon_frames(speed_kmh: float, cfg: ExpertConfig = DEFAULT) -> int:
    """Frames (at 20 Hz) of the collision forecast: 40 (2 s) below 80 km/h, else 60 (3 s)."""
    return cfg.horizon_slow_frames if speed_kmh < cfg.horizon_fast_kmh else cfg.horizon_fast_frames
