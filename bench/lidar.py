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

from sim.sensors.lidar import LidarSpec, scan_world, world_boxes
from sim.sensors.weather import apply_look, look, weather_from_name
from sim.standard import standard_world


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
