"""The leaderboard's agent interface (leaderboard/autoagents/autonomous_agent.py), so that an
existing sensors-track agent runs here with only its imports changed:

    from leaderboard.autoagents.autonomous_agent import AutonomousAgent, Track  # CARLA
    import carla; carla.VehicleControl(...)
    ->
    from scenarios.agent_api import AutonomousAgent, Track, VehicleControl       # here

A module defines `get_entry_point()` returning its agent class's name; the class has
`setup(path_to_conf_file)`, `sensors()` (dicts: scenarios.agent_sensors), `run_step(input_data,
timestamp)` -> `VehicleControl` and `destroy()`; the evaluator calls `set_global_plan(gps, world)`
before the first step. `scenarios.agent_driver.AgentDriver` runs such an agent as a route-runner
driver.

Global plan: the evaluator hands the dense route (one point per metre) to
`set_global_plan`, whose base version keeps, as the leaderboard's, only the points
`downsample_route` picks (at most 200 m apart, and wherever the road option changes); an agent
that wants every point overrides it, as leaderboard agents do. Both plans:
`global_plan_world_coord` = [(Transform, RoadOption), ...]
(`world_plan`: carla.Transform-like entries, `.location.x / .y / .z` in world m and
`.rotation.yaw` in degrees) and `global_plan_gps` = [({"lat", "lon", "z"}, RoadOption), ...]
from `gnss_of` (CARLA's conversion, reference latitude / longitude 0). As the leaderboard's
evaluator: the agent is built, given its plan, then set up; `run_step` gets the simulated
time after the tick it answers (0.05 s first); the base class's `run_step` returns a zero
control.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np

from sim.types import RoadOption

EARTH_RADIUS_M = 6378137.0  # CARLA's EARTH_RADIUS_EQUA
LAT_REF_DEG = 0.0
LON_REF_DEG = 0.0

@dataclass(frozen=True)
class Location:
    """carla.Location's fields (world m)."""

    x: float
    y: float
    z: float = 0.0

    def distance(self, other: Location) -> float:
        return math.dist((self.x, self.y, self.z), (other.x, other.y, other.z))


@dataclass(frozen=True)
class Rotation:
    """carla.Rotation's fields (degrees)."""

    pitch: float = 0.0
    yaw: float = 0.0
    roll: float = 0.0


@dataclass(frozen=True)
class Transform:
    """carla.Transform's fields."""

    location: Location
    rotation: Rotation = Rotation()


Plan = list[tuple[Transform, RoadOption]]
GpsPlan = list[tuple[dict[str, float], RoadOption]]


def world_plan(points: np.ndarray, headings: np.ndarray, options: np.ndarray) -> Plan:
    """The leaderboard's world-coordinate plan of a route: points (N, 2) m, headings (N,)
    rad, options (N,) RoadOption ints."""
    return [(Transform(Location(float(x), float(y)), Rotation(yaw=math.degrees(float(h)))),
             RoadOption(int(o))) for (x, y), h, o in zip(points, headings, options, strict=True)]


class Track(Enum):
    """The leaderboard's tracks. The MAP tracks need `sensor.opendrive_map`, which this
    simulator cannot give yet (our maps are not written as OpenDRIVE): they are refused."""

    SENSORS = "SENSORS"
    MAP = "MAP"
    SENSORS_QUALIFIER = "SENSORS_QUALIFIER"
    MAP_QUALIFIER = "MAP_QUALIFIER"


@dataclass
class VehicleControl:
    """carla.VehicleControl's fields: throttle [0, 1], steer [-1, 1] (positive turns right),
    brake [0, 1], hand_brake (full brake here), reverse / manual_gear_shift / gear (accepted,
    ignored: the ego has no reverse or gears). Mutable like CARLA's, so agents can fill it."""

    throttle: float = 0.0
    steer: float = 0.0
    brake: float = 0.0
    hand_brake: bool = False
    reverse: bool = False
    manual_gear_shift: bool = False
    gear: int = 0

    def as_tuple(self) -> tuple[float, float, float]:
        """(throttle, steer, brake) clipped to their ranges; hand_brake brakes fully."""
        def clip(v: float, lo: float, hi: float) -> float:
            v = float(v)
            return lo if not math.isfinite(v) else min(max(v, lo), hi)

        brake = 1.0 if self.hand_brake else clip(self.brake, 0.0, 1.0)
        return clip(self.throttle, 0.0, 1.0), clip(self.steer, -1.0, 1.0), brake


def gnss_of(x: float, y: float, z: float = 0.0) -> tuple[float, float, float]:
    """World (x, y, z) m -> (lat, lon, alt) degrees / m, as CARLA's GNSS and the leaderboard's
    `_location_to_gps` compute it (Mercator about LAT_REF_DEG / LON_REF_DEG; world y points
    south, as CARLA's)."""
    scale = math.cos(math.radians(LAT_REF_DEG))
    mx = scale * math.radians(LON_REF_DEG) * EARTH_RADIUS_M + x
    my = scale * EARTH_RADIUS_M * math.log(math.tan(math.radians(90.0 + LAT_REF_DEG) / 2)) - y
    lon = math.degrees(mx / (EARTH_RADIUS_M * scale))
    lat = 360.0 * math.atan(math.exp(my / (EARTH_RADIUS_M * scale))) / math.pi - 90.0
    return lat, lon, float(z)


PLAN_SAMPLE_M = 200.0  # the leaderboard's AutonomousAgent.set_global_plan sample distance


def downsample_route(plan: Plan, sample_m: float = PLAN_SAMPLE_M) -> list[int]:
    """Indices of the plan points the leaderboard keeps (its route_manipulation.py): the
    first and the last, every lane-change point, the first point of every change of road
    option (but right after a lane change), and a point once more than `sample_m` m were
    travelled since the last one kept (measured over the points in between)."""
    lane_change = (RoadOption.CHANGELANELEFT, RoadOption.CHANGELANERIGHT)
    keep: list[int] = []
    travelled = 0.0
    previous: RoadOption | None = None
    for i, (transform, option) in enumerate(plan):
        if (previous is None or option in lane_change
                or (option != previous and previous not in lane_change)
                or travelled > sample_m or i == len(plan) - 1):
            keep.append(i)
            travelled = 0.0
        else:
            travelled += transform.location.distance(plan[i - 1][0].location)
        previous = option
    return keep


def gps_plan(plan: Plan) -> GpsPlan:
    """The world plan as the leaderboard's GPS plan: [({"lat", "lon", "z"}, RoadOption)]."""
    out: GpsPlan = []
    for t, option in plan:
        lat, lon, z = gnss_of(t.location.x, t.location.y)
        out.append(({"lat": lat, "lon": lon, "z": z}, option))
    return out


class AutonomousAgent:
    """Base class of leaderboard-style agents (the leaderboard's AutonomousAgent, same names).

    Subclasses implement `setup`, `sensors` and `run_step`; `destroy` is optional. The
    constructor takes the leaderboard's (carla_host, carla_port, debug) and ignores the first
    two (there is no server)."""

    def __init__(self, carla_host: str | None = None, carla_port: int | None = None,
                 debug: bool = False) -> None:
        self.track = Track.SENSORS
        self._global_plan: GpsPlan | None = None
        self._global_plan_world_coord: Plan | None = None
        self.wallclock_t0: float | None = None
        self.debug = debug

    def setup(self, path_to_conf_file: str) -> None:
        """Initialise from a configuration file path ("" when none was given)."""

    def sensors(self) -> list[dict[str, Any]]:
        """The sensors this agent needs: dicts with type, id and the mount / image keys
        (scenarios.agent_sensors)."""
        return []

    def run_step(self, input_data: dict[str, tuple[int, Any]], timestamp: float
                 ) -> VehicleControl:
        """One 20 Hz step: input_data[sensor id] = (frame, data); timestamp in s. The base
        class returns a zero control, as the leaderboard's."""
        return VehicleControl()

    def destroy(self) -> None:
        """Release what `setup` took; called once at the end of each route."""

    def set_global_plan(self, global_plan_gps: GpsPlan, global_plan_world_coord: Plan) -> None:
        """The route: GPS and world-coordinate (position, RoadOption) pairs (module doc),
        kept at the points `downsample_route` picks, as the leaderboard keeps them."""
        ids = downsample_route(global_plan_world_coord)
        self._global_plan = [global_plan_gps[i] for i in ids]
        self._global_plan_world_coord = [global_plan_world_coord[i] for i in ids]


def compass_of(heading_rad: float) -> float:
    """CARLA's IMU compass (rad, 0 = north = world -y, clockwise) for a world heading (rad,
    from +x towards +y): heading + pi / 2 wrapped to [0, 2 pi)."""
    return float((heading_rad + math.pi / 2) % (2 * math.pi))


def bgra(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (H, W, 4) uint8 BGRA (alpha 255), CARLA's camera image layout."""
    out = np.empty((*rgb.shape[:2], 4), np.uint8)
    out[..., :3] = rgb[..., ::-1]
    out[..., 3] = 255
    return out


__all__ = ["PLAN_SAMPLE_M", "AutonomousAgent", "Location", "Rotation", "Track", "Transform",
           "VehicleControl", "bgra", "compass_of", "downsample_route", "gnss_of", "gps_plan",
           "world_plan"]
