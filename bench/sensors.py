"""Sensor speed on the standard scene of bench/sim_step.py (urban 3x3, 60 vehicles, 30
pedestrians, the ego on a route, ~100 steps in): all six cameras (RGB) at 704x384 and at
1600x900 (ClearNoon: the default Look, with its light haze post pass), the default 32-channel
LiDAR (`scan_world`) and the top-down BEV (400x400). The cameras are timed as datasets render
them: one `render_rig` call for the six (their faces projected in one pass, then each camera
drawn). Medians over repetitions, one core.
Prints one JSON object as its last line: cams6_704x384_ms, cams6_1600x900_ms, lidar_ms,
bev_ms, plus context: scene_ms (the per-frame
snapshot all cameras share), the six cameras with depth and semantics too, without
anti-aliasing, under the HardRainNoon and ClearNight presets (the weather light and post pass:
datasets mix weathers), and the fastest repetition. Configurations are timed interleaved.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import time

import cv2
import numpy as np

from sim.sensors.camera import rig
from sim.sensors.lidar import LidarSpec, scan_world
from sim.sensors.raster import render_rig
from sim.sensors.scene import Scene
from sim.sensors.weather import PRESETS
from sim.standard import standard_world
from sim.topdown import TopDownRenderer, View

cv2.setNumThreads(1)


def interleaved_ms(fns: dict, reps: int) -> dict[str, list[float]]:
    """Time each function once per repetition, interleaved (so that load changes on a shared
    machine hit every configuration alike). Returns {name: [ms per repetition]}."""
    for fn in fns.values():
        fn()  # warm caches
    out: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(reps):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            out[k].append(1000.0 * (time.perf_counter() - t0))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--reps", type=int, default=30)
    args = ap.parse_args()
    world = standard_world(args.steps)
    scene = Scene.from_world(world)
    small, big = rig(704, 384), rig(1600, 900)

    def cams(specs, **kw):
        return lambda: render_rig(scene, specs, depth=False, semantic=False, **kw)

    def cams_in(name: str):  # RGB under a weather preset (its light, fog, rain), as datasets
        return lambda: render_rig(scene, small, PRESETS[name], np.random.default_rng(0),
                                  depth=False, semantic=False)

    td = TopDownRenderer(world.map)
    lidar = LidarSpec(channels=32)
    view = View(400, 400, 0.25, (float(world.ego.x), float(world.ego.y)))
    t = interleaved_ms({
        "cams6_704x384_ms": cams(small),
        "cams6_1600x900_ms": cams(big),
        "lidar_ms": lambda: scan_world(world, lidar),
        "bev_ms": lambda: td.render_world(world, view),
        "scene_ms": lambda: Scene.from_world(world),
        "cams6_704x384_rgb_depth_sem_ms": lambda: render_rig(scene, small),
        "cams6_704x384_no_aa_ms": cams(small, antialias=False),
        "cams6_704x384_hardrainnoon_ms": cams_in("HardRainNoon"),
        "cams6_704x384_clearnight_ms": cams_in("ClearNight"),
    }, args.reps)
    out = {k: round(float(np.median(v)), 2) for k, v in t.items()}
    out["cams6_704x384_min_ms"] = round(float(np.min(t["cams6_704x384_ms"])), 2)
    out["faces_in_scene"] = len(scene.faces)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
