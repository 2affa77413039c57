"""Contact sheets: the six camera views (and a BEV) in one picture, plus a demo writer.

`python -m sim.sensors.contact --out DIR [--steps N] [--seed S] [--width W --height H]` steps the
standard urban scene (60 vehicles, 30 pedestrians, the ego on a route), renders the default rig
and writes per camera rgb / depth / semantic PNGs, `bev.png` and `contact_sheet.png` to DIR.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from sim.config import WorldConfig
from sim.follower import RouteFollower
from sim.route import random_route
from sim.sensors.camera import CameraSpec, rig
from sim.sensors.raster import CameraImage, render_camera
from sim.sensors.scene import Scene
from sim.sensors.semantic import colorize
from sim.world import World

LAYOUT = (("CAM_FRONT_LEFT", "CAM_FRONT", "CAM_FRONT_RIGHT"),
          ("CAM_BACK_LEFT", "CAM_BACK", "CAM_BACK_RIGHT"))


def depth_to_rgb(depth: np.ndarray, max_m: float = 80.0) -> np.ndarray:
    """Depth (H, W) m -> grey RGB (H, W, 3) uint8, near bright, >= max_m black."""
    g = (255 * (1 - np.clip(depth / max_m, 0, 1))).astype(np.uint8)
    return np.repeat(g[..., None], 3, 2)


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


def standard_world(steps: int = 100, seed: int = 0) -> World:
    """The scene of bench/sim_step.py's scene_step_time, stepped `steps` times."""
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


def main() -> None:
    from sim.topdown import TopDownRenderer, View

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--width", type=int, default=704)
    ap.add_argument("--height", type=int, default=384)
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    world = standard_world(a.steps, a.seed)
    scene = Scene.from_world(world)
    specs: tuple[CameraSpec, ...] = rig(a.width, a.height)
    images = {s.id: render_camera(scene, s) for s in specs}
    for cid, im in images.items():
        cv2.imwrite(str(a.out / f"{cid}.png"), im.rgb[:, :, ::-1])
        cv2.imwrite(str(a.out / f"{cid}_depth.png"), depth_to_rgb(im.depth))
        cv2.imwrite(str(a.out / f"{cid}_semantic.png"), colorize(im.semantic)[:, :, ::-1])
    t = world.actors()
    bev = TopDownRenderer(world.map).render(
        View(400, 400, 0.25, (float(world.ego.x), float(world.ego.y))),
        {"xy": t.xy, "heading": t.heading, "length": t.length, "width": t.width, "kind": t.kind,
         "ego": t.id == 0}, world.light_state)
    cv2.imwrite(str(a.out / "bev.png"), bev[:, :, ::-1])
    cv2.imwrite(str(a.out / "contact_sheet.png"), contact_sheet(images, bev)[:, :, ::-1])
    print(a.out / "contact_sheet.png")


if __name__ == "__main__":
    main()
