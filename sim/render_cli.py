"""`drivecot-render`: every sensor of one scene to PNG files.

    drivecot-render --map urban --weather ClearNoon --seed 0 --out DIR [--steps 140]
                    [--width 704 --height 384]

Steps the standard scene (`sim.standard.standard_world`: traffic, pedestrians, the ego on
a route through junctions) `--steps` times (the default 140 puts the ego of urban seed 0 about
16 m before the stop line of a signalised junction), renders the default six-camera rig under
the weather preset and writes to DIR: CAM_*.png (RGB), CAM_*_depth.png (16-bit, cm along the
optical axis, the sky and anything past 655.35 m saturated at 65535), CAM_*_semantic.png
(CARLA palette), lidar.png (a 32-channel scan from above, 50 m to each edge), bev.png
(top-down, 100 m across) and contact_sheet.png (the six views and the BEV). A bad --weather
exits non-zero naming the valid presets.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from sim.maps import MAP_BUILDERS
from sim.sensors.camera import rig
from sim.sensors.contact import contact_sheet
from sim.sensors.lidar import LidarSpec, lidar_topdown_png, scan_world
from sim.sensors.raster import render_rig
from sim.sensors.scene import Scene
from sim.sensors.semantic import colorize
from sim.sensors.weather import PRESETS, weather_from_name
from sim.standard import standard_world
from sim.topdown import TopDownRenderer, View


def _save_rgb(path: Path, rgb: np.ndarray) -> None:
    cv2.imwrite(str(path), np.ascontiguousarray(rgb[:, :, ::-1]))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="drivecot-render", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--map", default="urban", choices=sorted(MAP_BUILDERS))
    ap.add_argument("--weather", default="ClearNoon", help=f"one of: {', '.join(PRESETS)}")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=140, help="warm-up steps (20 Hz)")
    ap.add_argument("--width", type=int, default=704)
    ap.add_argument("--height", type=int, default=384)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    try:
        weather_from_name(a.weather)
    except ValueError as e:
        ap.error(str(e))
    a.out.mkdir(parents=True, exist_ok=True)
    world = standard_world(a.steps, a.seed, a.map, a.weather)
    images = render_rig(Scene.from_world(world), rig(a.width, a.height), world.weather,
                        np.random.default_rng(a.seed))
    for cid, im in images.items():
        _save_rgb(a.out / f"{cid}.png", im.rgb)
        cm = np.clip(np.round(im.depth * 100.0), 0, 65535).astype(np.uint16)
        cv2.imwrite(str(a.out / f"{cid}_depth.png"), cm)
        _save_rgb(a.out / f"{cid}_semantic.png", colorize(im.semantic))
    cv2.imwrite(str(a.out / "lidar.png"), lidar_topdown_png(scan_world(world, LidarSpec())))
    bev = TopDownRenderer(world.map).render_world(
        world, View(400, 400, 0.25, (float(world.ego.x), float(world.ego.y))))
    _save_rgb(a.out / "bev.png", bev)
    _save_rgb(a.out / "contact_sheet.png", contact_sheet(images, bev))
    print(a.out / "contact_sheet.png")


if __name__ == "__main__":
    main()
