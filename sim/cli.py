"""`drivecot-sim`: simulate a town with traffic and the ego following a route, and write a
top-down video, a contact sheet and a JSON summary.

    drivecot-sim --map urban --seconds 30 --seed 0 --out out/sim
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import numpy as np

from sim.config import DT, WorldConfig
from sim.follower import RouteFollower
from sim.maps import MAP_BUILDERS
from sim.route import random_route
from sim.topdown import TopDownRenderer, View
from sim.world import World


def run(map_name: str, seconds: float, seed: int, out: Path, vehicles: int, pedestrians: int,
        video: bool = True) -> dict:
    """Simulate and write `out`/topdown.mp4, contact_sheet.png and summary.json."""
    out.mkdir(parents=True, exist_ok=True)
    world = World(WorldConfig(map=map_name, vehicles_count=vehicles,
                              pedestrians_count=pedestrians))
    rng = np.random.default_rng(seed)
    route = random_route(world.map, rng, 400.0)
    world.reset(seed, route.points[0], float(route.heading[0]))
    driver = RouteFollower(route)
    renderer = TopDownRenderer(world.map, px_per_m=5.0)
    size = 480
    writer = None
    if video:
        writer = cv2.VideoWriter(str(out / "topdown.mp4"), cv2.VideoWriter_fourcc(*"mp4v"),
                                 10.0, (size, size))
    steps = round(seconds / DT)
    sheet, collisions = [], []
    sim_time = 0.0
    t_start = time.perf_counter()
    for k in range(steps):
        t0 = time.perf_counter()
        events = world.step(*driver.drive(world))
        sim_time += time.perf_counter() - t0
        collisions += [ev.__dict__ | {"kind_a": ev.kind_a.name, "kind_b": ev.kind_b.name}
                       for ev in events]
        if k % 2 == 0 and (writer is not None or k % max(steps // 8, 1) == 0):
            img = renderer.render_world(world, View(size, size, 0.25, tuple(world.ego.xy)),
                                        route.points)
            if writer is not None:
                writer.write(img[:, :, ::-1])
            if k % max(steps // 8, 1) == 0 and len(sheet) < 8:
                sheet.append(img)
        if driver.i >= len(route) - 3:
            break
    if writer is not None:
        writer.release()
    while len(sheet) < 8:
        sheet.append(np.zeros((size, size, 3), np.uint8))
    grid = np.vstack([np.hstack(sheet[:4]), np.hstack(sheet[4:8])])
    cv2.imwrite(str(out / "contact_sheet.png"), grid[:, :, ::-1])
    summary = {
        "map": map_name, "seed": seed, "simulated_s": round(world.t, 2), "steps": world.steps,
        "wall_s": round(time.perf_counter() - t_start, 2),
        "world_steps_per_s": round(world.steps / max(sim_time, 1e-9), 1),
        "vehicles": len(world.traffic), "pedestrians": len(world.walkers.id),
        "route_m": round(route.length_m, 1), "route_progress_m": driver.progress_m(),
        "collisions": collisions,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="drivecot-sim", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--map", default="urban", choices=sorted(MAP_BUILDERS))
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--vehicles", type=int, default=WorldConfig.vehicles_count)
    ap.add_argument("--pedestrians", type=int, default=WorldConfig.pedestrians_count)
    ap.add_argument("--out", type=Path, default=Path("out/sim"))
    ap.add_argument("--no-video", action="store_true")
    a = ap.parse_args(argv)
    if a.seconds <= 0:
        ap.error(f"--seconds must be > 0, got {a.seconds}")
    s = run(a.map, a.seconds, a.seed, a.out, a.vehicles, a.pedestrians, not a.no_video)
    print(json.dumps({k: v for k, v in s.items() if k != "collisions"} |
                     {"collisions": len(s["collisions"])}))
    print(f"wrote {a.out}/topdown.mp4, contact_sheet.png, summary.json")


if __name__ == "__main__":
    main()
