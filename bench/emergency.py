"""What the emergency brake (agent.emergency) costs the closed-loop agent: the shipped default
agent (`ckpt:default`) drives the standard scene of bench/sim_step.py (urban grid, 60 vehicles,
30 pedestrians) for `--ticks` ticks with the brake on and, from the same start, off; one torch
thread. The baseline is the driver without it, in the same run.

Prints one JSON object as its last line: step_ms_aeb, step_ms_no_aeb (mean wall ms of a
driver step: rendering and the model every 5 ticks, the LiDAR scan every 2 with the brake),
aeb_cost_ratio (their ratio), scan_ms (median of the brake's scan alone: LiDAR, gap track,
mover blobs and forecast), ticks.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import time

import numpy as np

from agent.driver import CheckpointDriver, DriverConfig
from sim.standard import StandardScene, standard_config


def drive(aeb: bool, ticks: int, seed: int) -> tuple[float, list[float]]:
    """(mean ms of a driver step, the brake's scans in ms) over `ticks` ticks of the
    standard scene driven by the default agent."""
    scene = StandardScene(standard_config(), seed)
    world, route = scene.world, scene.driver.route
    driver = CheckpointDriver("default", DriverConfig(aeb=aeb))
    driver.reset(world.map, route)
    scans: list[float] = []
    brake = driver._aeb_kmh

    def timed(w, target_kmh, returns) -> float:  # the scan ticks: LiDAR, track, movers
        t0 = time.perf_counter()
        out = brake(w, target_kmh, returns)
        if driver.tick % driver.config.emergency.every_ticks == 0:
            scans.append(1000.0 * (time.perf_counter() - t0))
        return out

    driver._aeb_kmh = timed
    total = 0.0
    for _ in range(ticks):
        t0 = time.perf_counter()
        controls = driver.step(world)
        total += time.perf_counter() - t0
        world.step(*controls)
    return 1000.0 * total / ticks, scans


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ticks", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    drive(True, 10, a.seed)  # warm-up: weights, trunk tracing, caches
    on, scans = drive(True, a.ticks, a.seed)
    off, _ = drive(False, a.ticks, a.seed)
    print(json.dumps({"step_ms_aeb": round(on, 3), "step_ms_no_aeb": round(off, 3),
                      "aeb_cost_ratio": round(on / off, 3),
                      "scan_ms": round(float(np.median(scans)), 3) if scans else None,
                      "ticks": a.ticks}))


if __name__ == "__main__":
    main()
