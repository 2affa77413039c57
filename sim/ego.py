"""The ego vehicle: a kinematic bicycle driven by throttle [0, 1], brake [0, 1], steer [-1, 1].

Control mapping (documented, CARLA-like sign: positive steer turns right, which in this world
frame is a positive heading change):
- longitudinal: a = throttle * accel_max * max(0, 1 - (v / v_engine)^2) - brake * brake_max
  - (rolling + drag * v^2) while moving; speed never goes negative (no reverse).
  With the defaults: 3.2 m/s^2 at standstill, -7.5 m/s^2 full brake, top speed about 141 km/h.
- lateral: front wheel angle delta = steer * max_steer_rad; slip angle at the centre of mass
  beta = atan(lr / wheelbase * tan(delta)); x' = v cos(psi + beta), y' = v sin(psi + beta),
  psi' = v / lr * sin(beta).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EgoConfig:
    """Vehicle constants (SI units)."""

    length_m: float = 4.9
    width_m: float = 2.0
    height_m: float = 1.5
    wheelbase_m: float = 2.9
    rear_to_cg_m: float = 1.45
    max_steer_rad: float = 0.6
    accel_max_mps2: float = 3.2
    v_engine_mps: float = 45.0
    brake_max_mps2: float = 7.5
    rolling_mps2: float = 0.15
    drag_per_m: float = 0.0004


@dataclass
class EgoState:
    """x, y (m), heading (rad), speed (m/s), acceleration (m/s^2), yaw rate (rad/s)."""

    x: float = 0.0
    y: float = 0.0
    heading: float = 0.0
    speed: float = 0.0
    accel: float = 0.0
    yaw_rate: float = 0.0

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


def longitudinal_accel(cfg: EgoConfig, speed: float, throttle: float, brake: float) -> float:
    """Acceleration (m/s^2) from throttle / brake at `speed` (m/s) before the standstill clamp."""
    engine = throttle * cfg.accel_max_mps2 * max(0.0, 1.0 - (speed / cfg.v_engine_mps) ** 2)
    resist = (cfg.rolling_mps2 + cfg.drag_per_m * speed * speed) if speed > 0 else 0.0
    return engine - brake * cfg.brake_max_mps2 - resist


def bicycle_step(cfg: EgoConfig, x: float, y: float, heading: float, speed: float,
                 throttle: float, steer: float, brake: float, dt: float
                 ) -> tuple[float, float, float, float, float]:
    """One step of the kinematic bicycle on plain floats (controls already in range).

    Returns x, y (m), heading (rad, wrapped), speed (m/s), yaw rate (rad/s)."""
    v_new = max(speed + longitudinal_accel(cfg, speed, throttle, brake) * dt, 0.0)
    v_mid = 0.5 * (speed + v_new)
    beta = math.atan(cfg.rear_to_cg_m / cfg.wheelbase_m * math.tan(steer * cfg.max_steer_rad))
    yaw_rate = v_mid / cfg.rear_to_cg_m * math.sin(beta)
    h_mid = heading + 0.5 * yaw_rate * dt
    x += v_mid * math.cos(h_mid + beta) * dt
    y += v_mid * math.sin(h_mid + beta) * dt
    heading = (heading + yaw_rate * dt + math.pi) % (2 * math.pi) - math.pi
    return x, y, heading, v_new, yaw_rate


def ego_step(cfg: EgoConfig, st: EgoState, throttle: float, steer: float, brake: float,
             dt: float) -> EgoState:
    """Advance the ego by dt (s). Controls are clipped to their ranges."""
    throttle = min(max(float(throttle), 0.0), 1.0)
    brake = min(max(float(brake), 0.0), 1.0)
    steer = min(max(float(steer), -1.0), 1.0)
    x, y, h, v, yaw_rate = bicycle_step(cfg, st.x, st.y, st.heading, st.speed, throttle, steer,
                                        brake, dt)
    return EgoState(x, y, h, v, (v - st.speed) / dt, yaw_rate)
