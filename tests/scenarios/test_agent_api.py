"""Leaderboard-style agents: the sensor declarations, the input formats, the adapter to the
route runner, loading agent files, and the example agent."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from scenarios.agent_api import (
    AutonomousAgent,
    Track,
    VehicleControl,
    compass_of,
    downsample_route,
    gnss_of,
    gps_plan,
    world_plan,
)
from scenarios.agent_driver import AgentDriver, AgentLoadError, load_agent_class
from scenarios.agent_sensors import (
    IMU_NOISE,
    LB_LIDAR,
    LeaderboardLidar,
    SensorSpecError,
    parse_sensors,
    read_sensors,
)
from scenarios.criteria import COLLISION_VEHICLE, VEHICLE_BLOCKED, CriteriaConfig
from scenarios.runner import run_route
from sim.sensors.lidar import scan_world
from sim.types import RoadOption
from sim.world import World
from tests.scenarios.criteria_helpers import ParkedCarAhead, config, short_route

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "leaderboard_agent.py"
MOUNT = {"x": 0.0, "y": 0.0, "z": 0.0, "roll": 0.0, "pitch": 0.0, "yaw": 0.0}
CAMERA = {"type": "sensor.camera.rgb", "id": "rgb", "x": 0.8, "y": 0.0, "z": 1.6, "roll": 0.0,
          "pitch": 0.0, "yaw": 0.0, "width": 64, "height": 32, "fov": 90}
LIDAR = {"type": "sensor.lidar.ray_cast", "id": "lidar", **MOUNT, "z": 1.8, "channels": 8,
         "points_per_second": 8 * 90 * 10}


class StandStill(AutonomousAgent):
    """Declares a speedometer and never moves."""

    def sensors(self):
        return [{"type": "sensor.speedometer", "id": "speed"}]

    def run_step(self, input_data, timestamp):
        return VehicleControl(brake=1.0)


class Rammer(AutonomousAgent):
    """Follows the world plan at 8 m/s (GNSS / compass / speedometer), blind to everything on
    the road; it keeps every point of the plan (the base class keeps the leaderboard's
    sparse sample)."""

    def set_global_plan(self, global_plan_gps, global_plan_world_coord):
        self._global_plan, self._global_plan_world_coord = global_plan_gps, global_plan_world_coord

    def setup(self, path_to_conf_file):
        self.i = 0

    def sensors(self):
        return [{"type": "sensor.speedometer", "id": "speed"},
                {"type": "sensor.other.gnss", "id": "gps", **MOUNT},
                {"type": "sensor.other.imu", "id": "imu", **MOUNT}]

    def run_step(self, input_data, timestamp):
        pts = np.array([(t.location.x, t.location.y) for t, _ in self._global_plan_world_coord])
        lat, lon, _ = input_data["gps"][1]
        pos = np.array([math.radians(lon) * 6378137.0, -math.radians(lat) * 6378137.0])
        self.i += int(np.argmin(np.linalg.norm(pts[self.i: self.i + 20] - pos, axis=1)))
        heading = input_data["imu"][1][-1] - math.pi / 2
        d = pts[min(self.i + 6, len(pts) - 1)] - pos
        side = -math.sin(heading) * d[0] + math.cos(heading) * d[1]
        speed = input_data["speed"][1]["speed"]
        return VehicleControl(throttle=1.0 if speed < 8.0 else 0.0, steer=0.3 * side)


class Recorder(AutonomousAgent):
    """Declares one of each sensor type and keeps what it was given."""

    def setup(self, path_to_conf_file):
        self.seen = []

    def sensors(self):
        return [CAMERA, LIDAR, {"type": "sensor.other.gnss", "id": "gps", **MOUNT},
                {"type": "sensor.other.imu", "id": "imu", **MOUNT},
                {"type": "sensor.speedometer", "id": "speed", "reading_frequency": 20}]

    def run_step(self, input_data, timestamp):
        self.seen.append((timestamp, input_data))
        return VehicleControl(throttle=0.5)


def test_an_agent_that_never_moves_ends_blocked_with_rc_near_zero():
    res = run_route(config(), short_route(), AgentDriver(StandStill), 0,
                    criteria_config=CriteriaConfig(blocked_s=2.0))
    assert res.termination == VEHICLE_BLOCKED
    assert res.results["scores"]["RC"] < 2.0 and res.ticks == pytest.approx(40, abs=2)


def test_an_agent_that_drives_into_the_car_ahead_gets_the_vehicle_collision_penalty():
    parked = ParkedCarAhead(30)
    res = run_route(config(), short_route(), AgentDriver(Rammer), 0, scenarios=[parked],
                    max_s=20.0)
    hits = [x for x in res.infractions if x.kind == COLLISION_VEHICLE]
    assert len(hits) == 1 and hits[0].actors == (parked.id,)
    assert res.results["scores"]["IS"] == pytest.approx(0.6)


def test_input_data_has_the_leaderboard_formats():
    route = short_route()
    driver = AgentDriver(Recorder)
    res = run_route(config(), route, driver, 0, scenarios=[ParkedCarAhead(25)], max_s=0.5)
    seen = driver.agent.seen
    assert len(seen) == res.ticks == 10
    assert seen[0][0] == pytest.approx(0.05)  # the leaderboard's first timestamp
    t, data = seen[-1]
    assert t == pytest.approx(0.5) and set(data) == {"rgb", "lidar", "gps", "imu", "speed"}
    assert all(frame == 9 for frame, _ in data.values())  # World.steps before the step
    img = data["rgb"][1]
    assert img.shape == (32, 64, 4) and img.dtype == np.uint8 and (img[..., 3] == 255).all()
    pts = data["lidar"][1]
    assert pts.dtype == np.float32 and pts.ndim == 2 and pts.shape[1] == 4
    assert len(pts) <= 64 * 938 // 2 + 64
    # the parked car ~25 m ahead shows in the sensor frame (x forward, z up from the sensor
    # 1.8 m above the ground): hits above the ground between 20 and 25 m straight ahead
    car = (pts[:, 0] > 20) & (pts[:, 0] < 25) & (np.abs(pts[:, 1]) < 2) & (pts[:, 2] > -1.5)
    assert car.any()
    speed = data["speed"][1]
    assert set(speed) == {"speed"} and speed["speed"] > 0.0
    gps, imu = data["gps"][1], data["imu"][1]
    assert gps.shape == (3,) and imu.shape == (7,)


def test_sensor_readings_match_the_world():
    world = World(config())
    route = short_route()
    world.reset(0, route.points[0], float(route.heading[0]))
    for _ in range(20):
        world.step(0.6, 0.2, 0.0)
    sensors = parse_sensors(Recorder().sensors())
    data = read_sensors(world, sensors, np.random.default_rng(0), np.random.default_rng(1))
    e = world.ego
    lat, lon, _ = data["gps"][1]  # within the leaderboard's noise (6 sigma)
    np.testing.assert_allclose(gnss_of(e.x, e.y)[:2], (lat, lon), rtol=0, atol=3e-5)
    np.testing.assert_allclose(data["imu"][1][[0, 1, 5, 6]],
                               [e.accel, e.speed * e.yaw_rate, e.yaw_rate, compass_of(e.heading)],
                               rtol=0, atol=6e-3)
    noisy = np.array([read_sensors(world, sensors, np.random.default_rng(0),
                                   np.random.default_rng(k))["imu"][1] for k in range(400)])
    np.testing.assert_allclose(noisy[:, :6].std(axis=0), IMU_NOISE, rtol=0.15)
    assert noisy[:, 6].std() == 0.0  # the compass has no noise in the leaderboard
    assert data["imu"][1][5] > 0  # steering right turns right: positive yaw rate
    # the camera is the rendered RGB as BGRA
    from sim.sensors import Scene, render_rig

    rgb = render_rig(Scene.from_world(world), sensors.cameras, world.weather,
                     np.random.default_rng(0), depth=False, semantic=False)["rgb"].rgb
    np.testing.assert_array_equal(data["rgb"][1][..., :3], rgb[..., ::-1])


def test_gnss_round_trip_and_compass():
    lat, lon, _ = gnss_of(1000.0, 0.0)
    assert lat == pytest.approx(0.0, abs=1e-12) and lon == pytest.approx(1000 / 111319.49, 1e-6)
    lat, _, _ = gnss_of(0.0, -1000.0)  # world y points south
    assert lat == pytest.approx(1000 / 111319.49, 1e-4)
    assert compass_of(-math.pi / 2) == pytest.approx(0.0)  # heading -y: north
    assert compass_of(0.0) == pytest.approx(math.pi / 2)  # east


@pytest.mark.parametrize(("change", "match"), [
    ({"type": "sensor.camera.depth"}, r"sensor 'rgb': type = 'sensor.camera.depth' is not one"),
    ({"fov": 0}, r"sensor 'rgb': fov = 0 must be in \(0, 180\)"),
    ({"fov": -10.0}, r"sensor 'rgb': fov = -10.0"),
    ({"width": 0}, r"sensor 'rgb': width = 0 must be an integer > 0"),
    ({"height": 12.5}, r"sensor 'rgb': height = 12.5"),
    ({"x": "front"}, r"sensor 'rgb': x = 'front' must be a finite number"),
    ({"id": ""}, r"sensor '#0': id = ''"),
])
def test_bad_camera_specs_name_the_sensor_field_and_value(change, match):
    with pytest.raises(SensorSpecError, match=match):
        parse_sensors([{**CAMERA, **change}])


def test_the_leaderboard_s_sensor_limits_and_tracks():
    cam = {"type": "sensor.camera.rgb", **MOUNT, "width": 64, "height": 32, "fov": 90}
    with pytest.raises(SensorSpecError, match=r"sensor 'far': x, y, z = \(2.5, 0.0, 2.0\) is "
                                              r"further than 3 m"):
        parse_sensors([{**cam, "id": "far", "x": 2.5, "z": 2.0}])
    eight = [{**cam, "id": f"c{k}"} for k in range(8)]
    assert len(parse_sensors(eight).cameras) == 8
    with pytest.raises(SensorSpecError, match=r"'c8': type = 'sensor.camera.rgb' is declared "
                                              r"more than the 8 allowed"):
        parse_sensors([*eight, {**cam, "id": "c8"}])
    with pytest.raises(SensorSpecError, match="more than the 4 allowed"):
        parse_sensors(eight[:5], qualifier=True)
    with pytest.raises(AgentLoadError, match=r"the MAP tracks need sensor\.opendrive_map"):
        AgentDriver(StandStill, track=Track.MAP)
    with pytest.raises(AgentLoadError, match=r"the agent's track is Track\.SENSORS, the "
                                             r"evaluation's Track\.SENSORS_QUALIFIER"):
        AgentDriver(StandStill, track=Track.SENSORS_QUALIFIER).check()


def test_bad_sensor_lists_are_clear():
    no_fov = {k: v for k, v in CAMERA.items() if k != "fov"}
    with pytest.raises(SensorSpecError, match=r"sensor 'rgb': fov = None is missing"):
        parse_sensors([no_fov])
    with pytest.raises(SensorSpecError, match=r"sensor 'rgb': id = 'rgb' is declared twice"):
        parse_sensors([CAMERA, {**LIDAR, "id": "rgb"}])
    with pytest.raises(SensorSpecError, match=r"sensor 'lidar': .*z=0.0 must be above"):
        parse_sensors([{**LIDAR, "z": 0.0}])
    with pytest.raises(SensorSpecError, match=r"sensor 'gps': roll = None is missing"):
        parse_sensors([{"type": "sensor.other.gnss", "id": "gps", "x": 0, "y": 0, "z": 0}])
    with pytest.raises(SensorSpecError, match="must return a list"):
        parse_sensors(None)


def test_a_lidar_gets_the_leaderboards_settings_whatever_it_declares():
    """As the leaderboard's agent wrapper: only the mount is the agent's."""
    s = parse_sensors([{**LIDAR, "range": 50.0, "upper_fov": 5.0, "lower_fov": -20.0}])
    (spec,) = s.lidars
    assert (spec.id, spec.channels, spec.columns, spec.range_m) == ("lidar", 64, 938, 85.0)
    assert (spec.upper_fov_deg, spec.lower_fov_deg, spec.z) == (10.0, -30.0, 1.8)


def test_a_lidar_tick_holds_half_a_turn_less_carlas_drop_off():
    """At 20 Hz ticks and 10 Hz rotation two consecutive ticks sweep the two halves of the
    turn; about 45 % of the rays and more of the faint ones are dropped, from the noise
    generator only (the same generator state, the same points)."""
    world = World(config())
    route = short_route()
    world.reset(0, route.points[0], float(route.heading[0]))
    (spec,) = parse_sensors([LIDAR]).lidars
    full = scan_world(world, spec)
    az = np.degrees(np.arctan2(full[:, 1], full[:, 0])) % 360.0
    halves = [LB_LIDAR.tick(full, k, 0.05, np.random.default_rng(3)) for k in (8, 9)]
    for k, pts in enumerate(halves):
        a = np.degrees(np.arctan2(pts[:, 1], pts[:, 0])) % 360.0
        assert np.all((a >= 180.0 * k) & (a < 180.0 * (k + 1)))
        swept = ((az >= 180.0 * k) & (az < 180.0 * (k + 1))).sum()
        assert 0.35 * swept < len(pts) < 0.56 * swept
    again = LB_LIDAR.tick(full, 8, 0.05, np.random.default_rng(3))
    assert np.array_equal(again, halves[0])
    # the intensity drop alone (no general drop): CARLA's intensity exp(-0.004 d) is above
    # its 0.8 limit up to 55.8 m, beyond it a point stays with 0.6 + 0.5 * intensity
    only = LeaderboardLidar(dropoff_general_rate=0.0)
    for d, kept in ((10.0, 1.0), (80.0, 0.6 + 0.5 * math.exp(-0.32))):
        pts = np.tile(np.array([[d, 0.0, -1.8, 0.5]], np.float32), (20000, 1))
        share = len(only.tick(pts, 0, 1.0, np.random.default_rng(5))) / len(pts)
        assert share == pytest.approx(kept, abs=0.01)


def test_control_conversion_clips_and_hand_brake_brakes():
    assert VehicleControl(2.0, -3.0, -1.0).as_tuple() == (1.0, -1.0, 0.0)
    assert VehicleControl(0.5, 0.1, 0.0, hand_brake=True).as_tuple() == (0.5, 0.1, 1.0)
    assert VehicleControl(float("nan"), 0.0, 0.0).as_tuple()[0] == 0.0


def _write(tmp_path, text: str) -> Path:
    p = tmp_path / "my_agent.py"
    p.write_text(text)
    return p


def test_agent_file_without_get_entry_point_is_a_clear_error(tmp_path):
    p = _write(tmp_path, "from scenarios.agent_api import AutonomousAgent\n"
                         "class A(AutonomousAgent):\n    pass\n")
    with pytest.raises(AgentLoadError, match=rf"agent file {p}: no get_entry_point\(\)"):
        load_agent_class(p)


def test_agent_file_naming_a_missing_class_or_not_an_agent(tmp_path):
    p = _write(tmp_path, "def get_entry_point():\n    return 'Nope'\n")
    with pytest.raises(AgentLoadError, match=r"returned 'Nope', which names nothing"):
        load_agent_class(p)
    p = _write(tmp_path, "def get_entry_point():\n    return 'A'\nclass A:\n"
                         "    def setup(self, c):\n        pass\n")
    with pytest.raises(AgentLoadError, match=r"not an agent class \(lacks sensors, run_step"):
        load_agent_class(p)
    with pytest.raises(AgentLoadError, match="does not exist"):
        load_agent_class(tmp_path / "missing.py")


def test_bad_sensor_spec_surfaces_at_reset(tmp_path):
    p = _write(tmp_path, "from scenarios.agent_api import AutonomousAgent\n"
                         "def get_entry_point():\n    return 'A'\n"
                         "class A(AutonomousAgent):\n    def sensors(self):\n"
                         "        return [{'type': 'sensor.speedometer', 'id': 's'},\n"
                         "                {'type': 'sensor.speedometer', 'id': 's'}]\n")
    driver = AgentDriver.from_file(p)
    with pytest.raises(SensorSpecError, match="'s': id = 's' is declared twice"):
        driver.check()


def test_the_leaderboard_s_call_order_plan_entries_and_default_control():
    calls = []

    class Probe(AutonomousAgent):
        def set_global_plan(self, global_plan_gps, global_plan_world_coord):
            calls.append("set_global_plan")
            super().set_global_plan(global_plan_gps, global_plan_world_coord)

        def setup(self, path_to_conf_file):
            calls.append("setup")
            t, option = self._global_plan_world_coord[0]  # the plan is there in setup
            self.first = (t.location.x, t.location.y, t.rotation.yaw, option)

        def sensors(self):
            calls.append("sensors")
            return [{"type": "sensor.camera.rgb", "id": "rgb", **MOUNT, "width": "64",
                     "height": "32", "fov": 90}]  # sizes as text, as CARLA takes them

    route = short_route()
    driver = AgentDriver(Probe)
    res = run_route(config(), route, driver, 0, max_s=0.2)
    assert calls == ["set_global_plan", "setup", "sensors"]
    x, y, yaw, option = driver.agent.first
    assert (x, y) == pytest.approx(tuple(route.points[0]))
    assert yaw == pytest.approx(math.degrees(route.heading[0])) and option == route.option_at(0)
    assert res.results["km_driven"] == 0.0  # the base run_step: zero control, no throttle
    assert AutonomousAgent().run_step({}, 0.05) == VehicleControl()


def _plan(options: list[RoadOption]) -> list:
    """A straight plan along x, one point per metre, with these options."""
    return world_plan(np.c_[np.arange(len(options), dtype=float), np.zeros(len(options))],
                      np.zeros(len(options)), np.array([int(o) for o in options]))


def test_the_plan_is_downsampled_as_the_leaderboard_does():
    """downsample_route: the first and last points, each option change (not the one right
    after a lane change), lane changes, and a point once over 200 m were travelled."""
    f, left, lcl = RoadOption.LANEFOLLOW, RoadOption.LEFT, RoadOption.CHANGELANELEFT
    options = [f] * 450 + [left] * 20 + [f] * 100 + [lcl] * 2 + [f] * 50
    plan = _plan(options)
    assert downsample_route(plan) == [0, 202, 404, 450, 470, 570, 571, 621]
    agent = AutonomousAgent()
    agent.set_global_plan(gps_plan(plan), plan)
    assert [t.location.x for t, _ in agent._global_plan_world_coord] == [
        0.0, 202.0, 404.0, 450.0, 470.0, 570.0, 571.0, 621.0]
    assert len(agent._global_plan) == 8 and agent._global_plan[3][1] == left
    assert downsample_route(_plan([f])) == [0]


def test_a_run_step_without_a_control_is_a_clear_error():
    class Bad(StandStill):
        def run_step(self, input_data, timestamp):
            return (0.0, 0.0, 1.0)

    res = run_route(config(), short_route(), AgentDriver(Bad), 0, max_s=0.1)
    assert res.termination == "agent_crashed"  # scored as the leaderboard scores a crash
    assert res.results["failure_message"].startswith("TypeError:")
    assert "must return a VehicleControl" in res.results["failure_message"]


def test_the_example_agent_loads_and_drives_along_the_route(tmp_path):
    driver = AgentDriver.from_file(EXAMPLE)
    assert driver.agent_class.__name__ == "RoutePIDAgent"
    route = short_route()
    res = run_route(config(), route, driver, 0, max_s=6.0)
    assert res.ticks == 120 and not res.infractions
    assert 5.0 < res.results["km_driven"] * 1000 < 60.0  # it drives off and stays on the route
    assert res.results["scores"]["RC"] > 100 * 5.0 / route.length_m
    driver.destroy()
    assert driver.agent is None
