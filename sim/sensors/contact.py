"""Contact sheets (the six camera views and a BEV in one picture) and the standard scene they
show (the one of bench/sim_step.py); `drivecot-render` (sim.render_cli) writes them.
"""

from __future__ import annotations

import cv2
import numpy as np

from sim.config import WorldConfig
from sim.follower import RouteFollower
from sim.route import random_route
from sim.sensors.raster import CameraImage
from sim.world import World

LAYOUT = (("CAM_FRONT_LEFT", "CAM_FRONT", "CAM_FRONT_RIGHT"),
          ("CAM_BACK_LEFT", "CAM_BACK", "CAM_BACK_RIGHT"))


def contact_sheet(images: dict[str, CameraImage], bev: np.ndarray | None = None) -> np.ndarray:
    """RGB (rows, cols, 3) uint8: the six views in two rows (front, back) as nuScenes shows
    them, labelled, with the BEV (RGB) scaled to the sheet height on the right."""
    rows = []
    for ids in LAYOUT:
        tiles = []
        for cid in ids:
            img = images[cid].rgb.copy()
            cv2.putText(img, cid, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2,
                        cv2.LINE_AA)
            tiles.append(img)
        rows.append(np.concatenate(tiles, 1))
    sheet = np.concatenate(rows, 0)
    if bev is not None:
        h = sheet.shape[0]
        b = cv2.resize(bev, (int(bev.shape[1] * h / bev.shape[0]), h),
                       interpolation=cv2.INTER_AREA)
        sheet = np.concatenate([sheet, b], 1)
    return sheet


def standard_world(steps: int = 100, seed: int = 0, map_name: str = "urban",
                   weather: str = "ClearNoon") -> World:
    """The scene of bench/sim_step.py's scene_step_time (60 vehicles, 30 pedestrians, the ego
    driving a random 600 m route by RouteFollower) on `map_name` under the `weather` preset,
    stepped `steps` times (20 Hz)."""
    cfg = WorldConfig(map=map_name, vehicles_count=60, pedestrians_count=30,
                      traffic_radius_m=2000.0, spawn_min_dist_m=0.0, weather=weather)
    world = World(cfg)
    rng = np.random.default_rng(seed)
    route = random_route(world.map, rng, 600.0)
    world.reset(seed, route.points[0], float(route.heading[0]))
    driver = RouteFollower(route)
    lt = world.map.lanes
    for _ in range(steps):
        e = world.ego
        limit = float(lt.speed_limit[world.ego_lane]) if world.ego_lane >= 0 else 8.0
        world.step(*driver.control(e.xy, e.heading, e.speed, limit, world.traffic.xy))
    return world
