"""Sensor speed on the standard scene of bench/sim_step.py (urban 3x3, 60 vehicles, 30
pedestrians, the ego on a route, ~100 steps in): all six cameras (RGB) at 704x384 and at
1600x900, and the top-down BEV (400x400). Medians over repetitions, one core.
Prints one JSON object as its last line: cams6_704x384_ms, cams6_1600x900_ms, bev_ms,
lidar_ms (null here: the LiDAR benchmark is its own), plus context (the scene snapshot cost and
the six cameras with depth and semantics too).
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
from sim.sensors.contact import standard_world
from sim.sensors.raster import render_camera
from sim.sensors.scene import Scene
from sim.topdown import TopDownRenderer, View

cv2.setNumThreads(1)


def median_ms(fn, reps: int) -> float:
    fn()  # warm caches
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1000.0 * float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--reps", type=int, default=30)
    args = ap.parse_args()
    world = standard_world(args.steps)
    scene = Scene.from_world(world)
    small, big = rig(704, 384), rig(1600, 900)

    def cams(specs, **kw):
        return lambda: [render_camera(scene, s, depth=False, semantic=False, **kw) for s in specs]

    out = {
        "cams6_704x384_ms": round(median_ms(cams(small), args.reps), 2),
        "cams6_1600x900_ms": round(median_ms(cams(big), max(args.reps // 3, 3)), 2),
        "lidar_ms": None,
    }
    td = TopDownRenderer(world.map)
    a = world.actors()
    actors = {"xy": a.xy, "heading": a.heading, "length": a.length, "width": a.width,
              "kind": a.kind, "ego": a.id == 0}
    view = View(400, 400, 0.25, (float(world.ego.x), float(world.ego.y)))
    out["bev_ms"] = round(median_ms(lambda: td.render(view, actors, world.light_state),
                                    args.reps), 2)
    out["scene_ms"] = round(median_ms(lambda: Scene.from_world(world), args.reps), 2)
    out["cams6_704x384_rgb_depth_sem_ms"] = round(median_ms(
        lambda: [render_camera(scene, s) for s in small], args.reps), 2)
    out["cams6_704x384_no_aa_ms"] = round(median_ms(cams(small, antialias=False), args.reps), 2)
    out["faces_in_scene"] = len(scene.faces)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
