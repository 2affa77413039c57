"""The sensors a leaderboard-style agent declares (`AutonomousAgent.sensors()`), checked, and
their readings in the leaderboard's formats.

Declarations: dicts with "type" and "id" and, by type (CARLA's sensor frame: x forward, y right,
z up, m; roll / pitch / yaw degrees, yaw positive turning right: the ego frame):
- sensor.camera.rgb: x, y, z, roll, pitch, yaw, width, height (px, integers > 0), fov
  (horizontal, degrees, in (0, 180)) -> (frame, (height, width, 4) uint8 BGRA, alpha 255);
- sensor.lidar.ray_cast: x, y, z (> 0), roll, pitch, yaw; every other attribute is the
  leaderboard's, whatever the agent declares, as its agent wrapper sets them (`LB_LIDAR`: 64
  channels, 85 m, +10 / -30 degrees, 600,000 points/s at 10 Hz) -> (frame, (N, 4) float32 x,
  y, z m in the sensor frame and intensity): as CARLA's LiDAR at 20 Hz ticks, each tick holds
  the half turn swept since the last (azimuths [180 k, 180 k + 180) degrees at frame k, from
  straight ahead turning right), with CARLA's drop-off (a general share of the rays, and
  below an intensity limit a share rising linearly to its zero-intensity rate, on CARLA's
  intensity exp(-attenuation * range)) drawn from the `noise` generator;
- sensor.other.gnss: x, y, z, roll, pitch, yaw -> (frame, (3,) float64 lat, lon degrees,
  altitude m) of the mount's position (`scenarios.agent_api.gnss_of`);
- sensor.other.imu: x, y, z, roll, pitch, yaw -> (frame, (7,) float64 accelerometer x, y, z
  m/s^2 (ego frame, gravity included: z = 9.81 on level ground), gyroscope x, y, z rad/s (z
  positive turning right), compass rad (`scenarios.agent_api.compass_of`)) at the ego's centre;
- sensor.speedometer: nothing else -> (frame, {"speed": m/s}).
Other keys (sensor_tick, reading_frequency, ...) are accepted and ignored, as the leaderboard
ignores those it does not use. Frame is `World.steps`. A bad declaration raises
`SensorSpecError` naming the sensor id, the field and its value; as the leaderboard's
`validate_sensor_configuration`: a mount further than 3 m from the ego's centre, or more
sensors of a type than the track allows (`LIMITS`: 8 cameras, 2 LiDARs, one GNSS / IMU /
speedometer; 4 and 1 on the qualifier tracks). GNSS and IMU readings carry the leaderboard's
Gaussian noise (`GNSS_NOISE_DEG`, `IMU_NOISE`), drawn from the `noise` generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from scenarios.agent_api import bgra, compass_of, gnss_of
from sim.sensors.camera import CameraSpec
from sim.sensors.lidar import ATTENUATION_PER_M, LidarSpec, scan_world
from sim.sensors.raster import render_rig
from sim.sensors.scene import Scene

CAMERA = "sensor.camera.rgb"
LIDAR = "sensor.lidar.ray_cast"
GNSS = "sensor.other.gnss"
IMU = "sensor.other.imu"
SPEEDOMETER = "sensor.speedometer"
MOUNT = ("x", "y", "z", "roll", "pitch", "yaw")
REQUIRED: dict[str, tuple[str, ...]] = {
    CAMERA: (*MOUNT, "width", "height", "fov"), LIDAR: MOUNT, GNSS: MOUNT, IMU: MOUNT,
    SPEEDOMETER: ()}
GRAVITY_MPS2 = 9.81
MAX_MOUNT_RADIUS_M = 3.0  # the leaderboard's MAX_ALLOWED_RADIUS_SENSOR
LIMITS = {CAMERA: 8, LIDAR: 2, GNSS: 1, IMU: 1, SPEEDOMETER: 1}  # the leaderboard's, per track
QUALIFIER_LIMITS = {CAMERA: 4, LIDAR: 1, GNSS: 1, IMU: 1, SPEEDOMETER: 1}
GNSS_NOISE_DEG = 0.000005  # lat / lon stddev (the leaderboard's; altitude: the same in m)
IMU_NOISE = np.array([0.001, 0.001, 0.015, 0.001, 0.001, 0.001])  # accel x y z, gyro x y z


LB_POINTS_PER_SECOND, LB_ROTATION_HZ, LB_CHANNELS = 600_000, 10.0, 64
LB_SCANNER = LidarSpec(
    channels=LB_CHANNELS, range_m=85.0, upper_fov_deg=10.0, lower_fov_deg=-30.0,
    points_per_channel=round(LB_POINTS_PER_SECOND / (LB_CHANNELS * LB_ROTATION_HZ)))


@dataclass(frozen=True)
class LeaderboardLidar:
    """The ray_cast LiDAR the leaderboard makes of every agent LiDAR
    (leaderboard/autoagents/agent_wrapper.py sets all its attributes but the mount):
    `scanner` its rays (64 channels, 85 m, +10 / -30 degrees, 600,000 points/s at
    `rotation_hz`: 938 per channel per turn), and CARLA's drop-off of their returns."""

    scanner: LidarSpec = LB_SCANNER
    rotation_hz: float = LB_ROTATION_HZ
    dropoff_general_rate: float = 0.45
    dropoff_intensity_limit: float = 0.8
    dropoff_zero_intensity: float = 0.4

    def spec(self, sid: str, mount: dict[str, float]) -> LidarSpec:
        """The scanner of sensor `sid` at `mount` (x, y, z, roll, pitch, yaw)."""
        return replace(self.scanner, id=sid, **mount)

    def tick(self, points: np.ndarray, frame: int, dt: float, rng: np.random.Generator
             ) -> np.ndarray:
        """The points (N, 4) of a full turn that CARLA's LiDAR returns at tick `frame`
        (module docstring): those of the azimuths swept during the tick, less the dropped
        ones."""
        sweep = min(360.0 * self.rotation_hz * dt, 360.0)
        start = (frame * sweep) % 360.0
        az = np.degrees(np.arctan2(points[:, 1], points[:, 0])) % 360.0
        pts = points[(az - start) % 360.0 < sweep]
        carla_intensity = np.exp(-ATTENUATION_PER_M * np.linalg.norm(pts[:, :3], axis=1))
        beta = 1.0 - self.dropoff_zero_intensity
        alpha = self.dropoff_zero_intensity / self.dropoff_intensity_limit
        keep = rng.random(len(pts)) >= self.dropoff_general_rate
        keep &= (carla_intensity > self.dropoff_intensity_limit) | (
            rng.random(len(pts)) < alpha * carla_intensity + beta)
        return pts[keep]


LB_LIDAR = LeaderboardLidar()


class SensorSpecError(ValueError):
    """A sensor declaration the simulator cannot provide."""


@dataclass(frozen=True)
class Mount:
    """A GNSS / IMU mount: id and position in the ego frame (m)."""

    id: str
    x: float
    y: float
    z: float


@dataclass(frozen=True)
class AgentSensors:
    """The checked declarations, by kind, in declaration order."""

    cameras: tuple[CameraSpec, ...] = ()
    lidars: tuple[LidarSpec, ...] = ()
    gnss: tuple[Mount, ...] = ()
    imu: tuple[Mount, ...] = ()
    speedometers: tuple[str, ...] = ()


def _bad(sid: Any, field: str, value: Any, why: str) -> SensorSpecError:
    return SensorSpecError(f"sensor {sid!r}: {field} = {value!r} {why}")


def _number(sid: str, d: dict, key: str) -> float:
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _bad(sid, key, v, "must be a finite number")
    return float(v)


def _size(sid: str, d: dict, key: str) -> int:
    v = d[key]
    if isinstance(v, str) and v.strip().isdigit():  # CARLA takes blueprint attributes as text
        v = int(v)
    ok = isinstance(v, int | float) and not isinstance(v, bool) and float(v).is_integer()
    if not ok or v <= 0:
        raise _bad(sid, key, v, "must be an integer > 0 (px)")
    return int(v)


def _lidar(sid: str, mount: dict[str, float]) -> LidarSpec:
    try:
        return LB_LIDAR.spec(sid, mount)
    except ValueError as e:
        raise SensorSpecError(f"sensor {sid!r}: {e}") from None


def _one(d: Any, i: int) -> tuple[str, str, Any]:
    """(type, id, spec object) of declaration number `i`."""
    if not isinstance(d, dict):
        raise SensorSpecError(f"sensor #{i}: must be a dict, not {d!r}")
    sid = d.get("id")
    if not isinstance(sid, str) or not sid:
        raise _bad(f"#{i}", "id", sid, "must be a non-empty string")
    kind = d.get("type")
    if kind not in REQUIRED:
        raise _bad(sid, "type", kind, f"is not one of {', '.join(REQUIRED)}")
    missing = [k for k in REQUIRED[kind] if k not in d]
    if missing:
        raise _bad(sid, missing[0], None,
                   f"is missing (a {kind} needs {', '.join(REQUIRED[kind])})")
    mount = {k: _number(sid, d, k) for k in MOUNT if k in REQUIRED[kind]}
    if kind == CAMERA:
        fov = _number(sid, d, "fov")
        if not 0.0 < fov < 180.0:
            raise _bad(sid, "fov", d["fov"], "must be in (0, 180) degrees")
        return kind, sid, CameraSpec(sid, **mount, fov=fov, width=_size(sid, d, "width"),
                                     height=_size(sid, d, "height"))
    if kind == LIDAR:
        return kind, sid, _lidar(sid, mount)
    if kind in (GNSS, IMU):
        return kind, sid, Mount(sid, mount["x"], mount["y"], mount["z"])
    return kind, sid, sid


def parse_sensors(decls: Any, qualifier: bool = False) -> AgentSensors:
    """Check `AutonomousAgent.sensors()`'s list (module docstring; `qualifier`: the limits of
    the qualifier tracks); SensorSpecError if bad."""
    if not isinstance(decls, list | tuple):
        raise SensorSpecError(f"sensors() must return a list of dicts, not {decls!r}")
    by_kind: dict[str, list] = {k: [] for k in REQUIRED}
    seen: set[str] = set()
    limits = QUALIFIER_LIMITS if qualifier else LIMITS
    for i, d in enumerate(decls):
        kind, sid, obj = _one(d, i)
        if sid in seen:
            raise _bad(sid, "id", sid, "is declared twice")
        seen.add(sid)
        if all(k in d for k in ("x", "y", "z")) and math.hypot(
                *(float(d[k]) for k in ("x", "y", "z"))) > MAX_MOUNT_RADIUS_M:
            raise _bad(sid, "x, y, z", tuple(d[k] for k in ("x", "y", "z")),
                       f"is further than {MAX_MOUNT_RADIUS_M:g} m from the ego's centre")
        by_kind[kind].append(obj)
        if len(by_kind[kind]) > limits[kind]:
            raise _bad(sid, "type", kind, f"is declared more than the {limits[kind]} allowed "
                                          f"on this track")
    return AgentSensors(tuple(by_kind[CAMERA]), tuple(by_kind[LIDAR]), tuple(by_kind[GNSS]),
                        tuple(by_kind[IMU]), tuple(by_kind[SPEEDOMETER]))


def read_sensors(world, sensors: AgentSensors, rng: np.random.Generator,
                 noise: np.random.Generator) -> dict[str, tuple[int, Any]]:
    """input_data for `run_step`: {id: (frame, data)} for every declared sensor of `world` (a
    `sim.world.World`) under its weather; only declared sensors are rendered. `rng` draws the
    cameras' rain streaks, `noise` the GNSS / IMU noise and the LiDAR drop-off (the world's own
    generator is left alone)."""
    frame, e = int(world.steps), world.ego
    out: dict[str, tuple[int, Any]] = {}
    if sensors.cameras:
        images = render_rig(Scene.from_world(world), sensors.cameras, world.weather, rng,
                            depth=False, semantic=False)
        out.update({cid: (frame, bgra(im.rgb)) for cid, im in images.items()})
    for spec in sensors.lidars:
        out[spec.id] = (frame, LB_LIDAR.tick(scan_world(world, spec), frame, world.dt,
                                                noise))
    c, s = math.cos(e.heading), math.sin(e.heading)
    for m in sensors.gnss:
        out[m.id] = (frame, np.array(gnss_of(e.x + c * m.x - s * m.y, e.y + s * m.x + c * m.y,
                                             m.z)) + noise.normal(0.0, GNSS_NOISE_DEG, 3))
    for m in sensors.imu:
        out[m.id] = (frame, np.array([e.accel, e.speed * e.yaw_rate, GRAVITY_MPS2, 0.0, 0.0,
                                      e.yaw_rate, compass_of(e.heading)])
                     + np.append(noise.normal(0.0, IMU_NOISE), 0.0))
    for sid in sensors.speedometers:
        out[sid] = (frame, {"speed": float(e.speed)})
    return out


__all__ = ["CAMERA", "GNSS", "IMU", "LB_LIDAR", "LIDAR", "LIMITS", "QUALIFIER_LIMITS",
           "SPEEDOMETER", "AgentSensors", "LeaderboardLidar", "Mount",
           "SensorSpecError", "parse_sensors", "read_sensors"]
