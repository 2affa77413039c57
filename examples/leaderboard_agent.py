"""An example sensors-track agent written as for the CARLA Leaderboard 2.0; only its imports
differ from a CARLA one:

    from leaderboard.autoagents import autonomous_agent
        -> from scenarios import agent_api as autonomous_agent
    import carla (carla.VehicleControl)
        -> from scenarios.agent_api import VehicleControl

It follows the GPS global plan, every point of it (it overrides `set_global_plan`, which
would keep only the leaderboard's sparse points: this agent sees no lane to follow between
them), with GNSS + IMU compass localisation and two PID controllers
(Transfuser's gains: turn on the angle to an aim point on the route, speed towards a target
speed that is lower in bends), reads the front camera (a learned model would consume it here;
this one only slows down when the picture is dark) and the speedometer. It sees no other road
user and no light: a baseline of the interface, not of driving.

    drivecot-eval --agent file:examples/leaderboard_agent.py --routes eval --out out/eval_example
"""

from __future__ import annotations

import json
import math
from collections import deque

import numpy as np

from scenarios import agent_api as autonomous_agent
from scenarios.agent_api import VehicleControl

M_PER_DEG = np.array([111324.60662786, 111319.490945])  # lat, lon degrees -> m near lat 0


def get_entry_point():
    return "RoutePIDAgent"


class PIDController:
    """A PID over a sliding window of errors (as Transfuser's)."""

    def __init__(self, k_p=1.0, k_i=0.0, k_d=0.0, n=20):
        self._k_p, self._k_i, self._k_d = k_p, k_i, k_d
        self._window = deque([0.0] * n, maxlen=n)

    def step(self, error):
        self._window.append(error)
        integral = float(np.mean(self._window)) if len(self._window) >= 2 else 0.0
        derivative = self._window[-1] - self._window[-2] if len(self._window) >= 2 else 0.0
        return self._k_p * error + self._k_i * integral + self._k_d * derivative


class RoutePIDAgent(autonomous_agent.AutonomousAgent):
    def setup(self, path_to_conf_file):
        self.track = autonomous_agent.Track.SENSORS
        self.config = {"cruise_speed": 7.0, "turn_speed": 4.0, "dark_factor": 0.75,
                       "aim_distance": 4.0}
        if path_to_conf_file:
            with open(path_to_conf_file) as f:
                self.config.update(json.load(f))
        self.turn_controller = PIDController(k_p=1.25, k_i=0.75, k_d=0.3, n=20)
        self.speed_controller = PIDController(k_p=5.0, k_i=0.5, k_d=1.0, n=20)
        self.route = None
        self.index = 0

    def sensors(self):
        return [
            {"type": "sensor.camera.rgb", "x": 0.8, "y": 0.0, "z": 1.6, "roll": 0.0,
             "pitch": 0.0, "yaw": 0.0, "width": 320, "height": 160, "fov": 70,
             "id": "rgb_front"},
            {"type": "sensor.other.gnss", "x": 0.0, "y": 0.0, "z": 0.0, "roll": 0.0,
             "pitch": 0.0, "yaw": 0.0, "sensor_tick": 0.05, "id": "gps"},
            {"type": "sensor.other.imu", "x": 0.0, "y": 0.0, "z": 0.0, "roll": 0.0,
             "pitch": 0.0, "yaw": 0.0, "sensor_tick": 0.05, "id": "imu"},
            {"type": "sensor.speedometer", "reading_frequency": 20, "id": "speed"},
        ]

    def set_global_plan(self, global_plan_gps, global_plan_world_coord):
        self._global_plan = global_plan_gps  # the dense plan, not the base class's sample
        self._global_plan_world_coord = global_plan_world_coord

    @staticmethod
    def _local(gps):
        """(lat, lon) degrees -> (x, y) m in the world frame (x east, y south)."""
        lat, lon = gps[0] * M_PER_DEG[0], gps[1] * M_PER_DEG[1]
        return np.array([lon, -lat])

    def _init_route(self):
        self.route = np.array([self._local((p["lat"], p["lon"])) for p, _ in self._global_plan])
        self.index = 0

    def _target_speed(self, image):
        ahead = self.route[self.index: self.index + 20]
        if len(ahead) >= 3:
            d = np.diff(ahead, axis=0)
            h = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
            bend = abs(h[-1] - h[0]) > math.radians(20)
        else:
            bend = False
        speed = self.config["turn_speed"] if bend else self.config["cruise_speed"]
        luma = image[image.shape[0] // 2:, :, :3].mean()  # BGRA: the lower half's mean
        return speed * (self.config["dark_factor"] if luma < 60 else 1.0)

    def run_step(self, input_data, timestamp):
        if self.route is None:
            self._init_route()
        _, image = input_data["rgb_front"]
        _, gps = input_data["gps"]
        _, imu = input_data["imu"]
        speed = input_data["speed"][1]["speed"]
        pos = self._local(gps)
        heading = imu[-1] - math.pi / 2  # compass 0 = north (-y)
        window = self.route[self.index: self.index + 30]
        self.index += int(np.argmin(np.linalg.norm(window - pos, axis=1)))
        aim_i = min(self.index + round(self.config["aim_distance"] + 0.5 * speed),
                    len(self.route) - 1)
        dx, dy = self.route[aim_i] - pos
        c, s = math.cos(heading), math.sin(heading)
        aim = np.array([c * dx + s * dy, -s * dx + c * dy])  # ego frame: x forward, y right
        angle = math.degrees(math.atan2(aim[1], aim[0])) / 90.0
        desired = self._target_speed(image) if self.index < len(self.route) - 3 else 0.0

        control = VehicleControl()
        control.steer = float(np.clip(self.turn_controller.step(angle), -1.0, 1.0))
        delta = float(np.clip(desired - speed, 0.0, 0.25))
        control.throttle = float(np.clip(self.speed_controller.step(delta), 0.0, 0.75))
        brake = desired < 0.4 or speed / max(desired, 1e-3) > 1.1
        control.brake = 1.0 if brake else 0.0
        if brake:
            control.throttle = 0.0
        control.hand_brake = False
        return control

    def destroy(self):
        self.route = None
