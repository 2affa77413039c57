"""The gymnasium environment `drivecot/Town-v0`, built on highway-env's `AbstractEnv`.

    env = gymnasium.make("drivecot/Town-v0", config={"map": "urban", "vehicles_count": 40},
                         render_mode="rgb_array")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(np.array([0.5, 0.0, 0.0]))

Action: Box(3) = throttle [0, 1], steer [-1, 1] (positive right), brake [0, 1] at 20 Hz.
Observation: the ego state, float32 (14,): see `OBS_FIELDS`. With a `sensors` config (see
`sim.sensors.suite`), e.g. config={"sensors": {"cameras": "default", "lidar": True, "bev": True}},
it is a Dict: "ego" (that state) plus every configured sensor (camera images, depth, semantics,
"LIDAR_TOP" + "LIDAR_TOP_count", "bev"), rendered under the config's `weather` preset.
Reward: metres of route progress per step, -10 on a collision. An episode terminates on
reaching the route's end (or on a collision with `terminate_on_collision`) and is truncated
after `duration_s`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import gymnasium as gym
import numpy as np
from highway_env.envs.common.abstract import AbstractEnv

from sim.config import DT, WorldConfig
from sim.route import Route, plan_route, random_route
from sim.sensors.suite import SensorSuite
from sim.topdown import TopDownRenderer, View
from sim.world import World

OBS_FIELDS = ("x_m", "y_m", "heading_rad", "speed_mps", "accel_mps2", "yaw_rate_rps",
              "lane_offset_m", "lane_heading_error_rad", "speed_limit_mps", "route_progress",
              "target_x_m", "target_y_m", "command", "route_left_m")
ENV_KEYS = {
    "route_length_m": 400.0,  # length of the random route when no `route` is given
    "route": None,  # optional [[x0, y0], [x1, y1]]: start and goal of the ego's route
    "duration_s": 120.0,
    "terminate_on_collision": False,
    "target_ahead_m": 10.0,  # how far ahead on the route the observed target point lies
    "screen_width": 600,
    "screen_height": 600,
    "m_per_px": 0.2,
    "simulation_frequency": 20,  # fixed: the world steps at 20 Hz
    "policy_frequency": 20,
    "sensors": None,  # None: the Box ego state; a dict: see sim.sensors.suite.SensorSuite
}


class TownEnv(AbstractEnv):
    """Drive the ego along a route through a town with traffic, signals and pedestrians."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 20}

    @classmethod
    def default_config(cls) -> dict:
        world = {f.name: f.default if f.default is not dataclasses.MISSING else f.default_factory()
                 for f in dataclasses.fields(WorldConfig)}
        world["traffic"], world["ego"] = {}, {}
        return {**world, **ENV_KEYS}

    def configure(self, config: dict | None) -> None:
        """Apply overrides; unknown keys and bad values raise ValueError naming them."""
        if not config:
            return
        for key, value in config.items():
            if key not in self.config:
                raise ValueError(f"drivecot/Town-v0 config: unknown key {key!r} (value "
                                 f"{value!r}); known: {sorted(self.config)}")
        merged = {**self.config, **config}
        for key in ("simulation_frequency", "policy_frequency"):
            if merged[key] != 20:
                raise ValueError(f"drivecot/Town-v0 config: {key!r} = {merged[key]!r}; the "
                                 "world steps at a fixed 20 Hz")
        for key in ("route_length_m", "duration_s", "target_ahead_m", "m_per_px"):
            if not isinstance(merged[key], int | float) or merged[key] <= 0:
                raise ValueError(f"drivecot/Town-v0 config: {key!r} = {merged[key]!r} must be "
                                 "a number > 0")
        for key in ("screen_width", "screen_height"):
            if not isinstance(merged[key], int) or merged[key] < 16:
                raise ValueError(f"drivecot/Town-v0 config: {key!r} = {merged[key]!r} must be "
                                 "an integer >= 16")
        self._world_config(merged)  # validates the world part
        if merged["sensors"] is not None:
            SensorSuite.from_config(merged["sensors"])  # validates the sensors
        self.config = merged

    @staticmethod
    def _world_config(config: dict) -> WorldConfig:
        names = {f.name for f in dataclasses.fields(WorldConfig)}
        return WorldConfig.from_dict({k: v for k, v in config.items() if k in names})

    def define_spaces(self) -> None:
        self.action_space = gym.spaces.Box(np.array([0.0, -1.0, 0.0], np.float32),
                                           np.array([1.0, 1.0, 1.0], np.float32),
                                           dtype=np.float32)
        ego = gym.spaces.Box(-np.inf, np.inf, (len(OBS_FIELDS),), np.float32)
        cfg = self.config["sensors"]
        self.suite: SensorSuite | None = None if cfg is None else SensorSuite.from_config(cfg)
        if self.suite is None:
            self.observation_space = ego
        else:
            self.observation_space = gym.spaces.Dict({"ego": ego, **self.suite.spaces()})

    # ---- episode ----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        gym.Env.reset(self, seed=seed)
        if options and "config" in options:
            self.configure(options["config"])
            self.define_spaces()
        self.time = 0.0
        self.steps = 0
        self.done = False
        self._reset()
        obs = self._observe()
        return obs, self._info(self.collisions)

    def _reset(self) -> None:
        wc = self._world_config(self.config)
        if getattr(self, "world", None) is None or self.world.config != wc:
            self.world = World(wc)
            self._renderer = None
            self._bev_renderer = None
        episode_seed = int(self.np_random.integers(2 ** 31 - 1))
        rng = np.random.default_rng(episode_seed)
        if self.config["route"] is not None:
            start, goal = np.asarray(self.config["route"], float)
            self.route: Route = plan_route(self.world.map, start, goal)
        else:
            self.route = random_route(self.world.map, rng, self.config["route_length_m"])
        self.world.reset(episode_seed, self.route.points[0], float(self.route.heading[0]))
        self._sensor_rng = np.random.default_rng(episode_seed)  # rain streaks
        self.route_index = 0
        self.collisions: list = [e for e in self.world.events if e.id_a == 0 or e.id_b == 0]

    def step(self, action):
        a = np.asarray(action, np.float64).reshape(3)
        throttle, steer, brake = (float(np.clip(a[0], 0, 1)), float(np.clip(a[1], -1, 1)),
                                  float(np.clip(a[2], 0, 1)))
        before = self.route_index
        events = self.world.step(throttle, steer, brake)
        self.steps += 1
        self.time = self.steps * DT
        self._advance_route()
        hit = [e for e in events if e.id_a == 0 or e.id_b == 0]
        self.collisions += hit
        reward = float(self.route_index - before) - (10.0 if hit else 0.0)
        terminated = self.route_index >= len(self.route) - 3 or bool(
            hit and self.config["terminate_on_collision"])
        truncated = self.time >= self.config["duration_s"]
        return self._observe(), reward, terminated, truncated, self._info(hit)

    def _advance_route(self) -> None:
        pts = self.route.points
        lo = self.route_index
        hi = min(lo + 40, len(pts))
        d = np.sum((pts[lo:hi] - self.world.ego.xy) ** 2, axis=1)
        self.route_index = lo + int(np.argmin(d))

    def _observe(self) -> np.ndarray | dict[str, np.ndarray]:
        ego = self._ego_state()
        if self.suite is None:
            return ego
        if self.suite.bev and self._bev_renderer is None:
            self._bev_renderer = TopDownRenderer(self.world.map,
                                                 px_per_m=1.0 / self.suite.bev_m_per_px)
        return {"ego": ego, **self.suite.observe(self.world, self._sensor_rng,
                                                 self._bev_renderer)}

    def _ego_state(self) -> np.ndarray:
        """The ego state (14,) float32, see OBS_FIELDS."""
        w, e = self.world, self.world.ego
        lt = w.map.lanes
        lane = w.ego_lane
        if lane >= 0:
            _, h = lt.pose(np.array([lane]), np.array([w.ego_s]))
            herr = (e.heading - float(h[0]) + math.pi) % (2 * math.pi) - math.pi
            limit = float(lt.speed_limit[lane])
        else:
            herr, limit = 0.0, 0.0
        n = len(self.route)
        j = min(self.route_index + int(self.config["target_ahead_m"]), n - 1)
        dx, dy = self.route.points[j] - e.xy
        c, s = math.cos(e.heading), math.sin(e.heading)
        return np.array([e.x, e.y, e.heading, e.speed, e.accel, e.yaw_rate, w.ego_d, herr, limit,
                         self.route_index / max(n - 1, 1), dx * c + dy * s, -dx * s + dy * c,
                         float(self.route.options[self.route_index]), n - 1 - self.route_index],
                        np.float32)

    def _info(self, hit: list | None = None) -> dict:
        w = self.world
        return {"speed": w.ego.speed, "crashed": bool(hit), "collisions": hit or [],
                "route_index": self.route_index, "route_length_m": self.route.length_m,
                "time_s": self.time, "lane": w.ego_lane, "n_actors": len(w.actors())}

    # ---- rendering --------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        """Top-down RGB (screen_height, screen_width, 3) uint8 centred on the ego."""
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = TopDownRenderer(self.world.map, px_per_m=1.0 / self.config["m_per_px"])
        view = View(self.config["screen_width"], self.config["screen_height"],
                    self.config["m_per_px"], tuple(self.world.ego.xy))
        return self._renderer.render_world(self.world, view, self.route.points)

    def close(self) -> None:
        self.done = True
