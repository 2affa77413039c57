"""The standard scene that benchmarks, the render command and tests share: an urban grid with
60 vehicles and 30 pedestrians spread over the whole map, the ego following a random route."""

from __future__ import annotations

import numpy as np

from sim.config import WorldConfig
from sim.follower import RouteFollower
from sim.route import random_route
from sim.world import World

ROUTE_M = 600.0


def standard_config(map_name: str = "urban", vehicles: int = 60, pedestrians: int = 30,
                    weather: str = "ClearNoon", map_params: dict | None = None) -> WorldConfig:
    """Traffic over the whole map (every junction active), spawned anywhere."""
    return WorldConfig(map=map_name, map_params=map_params or {}, vehicles_count=vehicles,
                       pedestrians_count=pedestrians, traffic_radius_m=2000.0,
                       spawn_min_dist_m=0.0, weather=weather)


class StandardScene:
    """A world with the ego driven along random routes by a `RouteFollower`; `step()` advances
    one 20 Hz step and starts a new route from a fresh episode when one is done."""

    def __init__(self, config: WorldConfig | None = None, seed: int = 0):
        self.world = World(config or standard_config())
        self.rng = np.random.default_rng(seed)
        self.seed = seed
        self.episodes = 0
        self._new_route()

    def _new_route(self) -> None:
        route = random_route(self.world.map, self.rng, ROUTE_M)
        self.world.reset(self.seed + self.episodes, route.points[0], float(route.heading[0]))
        self.episodes += 1
        self.driver = RouteFollower(route)

    def step(self) -> None:
        if self.driver.i >= len(self.driver.route) - 5:
            self._new_route()
        self.world.step(*self.driver.drive(self.world))


def standard_world(steps: int = 100, seed: int = 0, map_name: str = "urban",
                   weather: str = "ClearNoon") -> World:
    """The standard scene on `map_name` under `weather`, stepped `steps` times."""
    scene = StandardScene(standard_config(map_name, weather=weather), seed)
    for _ in range(steps):
        scene.step()
    return scene.world
