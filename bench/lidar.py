"""LiDAR and weather-effect speed on the standard scene of bench/sim_step.py.

Standard scene: urban grid (3x3 blocks), 60 vehicles, 30 pedestrians, the ego on a random route,
stepped `--warmup` steps before timing. Times `scan_world` with the default 32-channel spec
(median of `--repeats`) and `apply_look` on a 704x384 frame under HardRainNoon (fog + rain).
Prints one JSON object as its last line: lidar_ms, points, apply_look_704x384_ms (+ context).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import time

import numpy as np

from sim.config import WorldConfig
from sim.follower import RouteFollower
from sim.route import random_route
from sim.sensors.lidar import LidarSpec, scan_world, world_boxes
from sim.sensors.weather import apply_look, look, weather_from_name
from sim.world import World


def standard_world(steps: int, seed: int = 0) -> World:
    """The bench/sim_step.py standard scene, stepped `steps` times along a random route."""
    cfg = WorldConfig(map="urban", vehicles_count=60, pedestrians_count=30,
                      traffic_radius_m=2000.0, spawn_min_dist_m=0.0)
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


def median_ms(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000.0 * float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--channels", type=int, default=32)
    args = ap.parse_args()
    world = standard_world(args.warmup)
    spec = LidarSpec(channels=args.channels)
    pts = scan_world(world, spec)
    lidar_ms = median_ms(lambda: scan_world(world, spec), args.repeats)

    rng = np.random.default_rng(0)
    h, w = 384, 704
    rgb = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    depth = np.broadcast_to(np.linspace(200.0, 2.0, h, dtype=np.float32)[:, None], (h, w)).copy()
    lk = look(weather_from_name("HardRainNoon"))
    look_ms = median_ms(lambda: apply_look(rgb, depth, lk, np.random.default_rng(1)),
                        args.repeats)
    out = {
        "lidar_ms": round(lidar_ms, 3),
        "points": len(pts),
        "apply_look_704x384_ms": round(look_ms, 3),
        "channels": spec.channels, "columns": spec.columns, "rays": spec.channels * spec.columns,
        "boxes": len(world_boxes(world)), "actors": len(world.actors()),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
