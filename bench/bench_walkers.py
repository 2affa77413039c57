"""Walker step cost: 30 walkers held around a point of the urban map, 60 vehicles on lanes.

Prints one JSON object (microseconds per `Walkers.step`) as its last line.
"""

from __future__ import annotations

import json
import time

import numpy as np

from sim.actors import IdSource
from sim.maps import build_map
from sim.types import LaneKind, LightState
from sim.walkers import Walkers


def main(steps: int = 2000, n_walkers: int = 30, n_vehicles: int = 60) -> dict:
    m = build_map("urban", seed=0)
    rng = np.random.default_rng(0)
    w = Walkers(m, np.random.default_rng(1), IdSource())
    center = m.junctions[len(m.junctions) // 2].center
    w.maintain(center, n_walkers, 80.0)
    lanes = np.flatnonzero(m.lanes.kind == LaneKind.DRIVING)
    lane = rng.choice(lanes, n_vehicles)
    s = rng.random(n_vehicles) * m.lanes.length[lane]
    vxy, vh = m.lanes.pose(lane, s)
    vs = rng.uniform(0.0, 12.0, n_vehicles)
    # lights alternate between all green and all red every 15 s
    ts = np.zeros(steps)
    for k in range(steps):
        red = (k // 300) % 2 == 1
        ls = np.full(len(m.lights), int(LightState.RED if red else LightState.GREEN))
        t0 = time.perf_counter()
        w.step(0.05, ls, vxy, vh, vs)
        ts[k] = time.perf_counter() - t0
    out = {"bench": "walkers_step", "walkers": len(w), "vehicles": n_vehicles, "steps": steps,
           "median_us": round(float(np.median(ts)) * 1e6, 1),
           "mean_us": round(float(np.mean(ts)) * 1e6, 1),
           "p90_us": round(float(np.percentile(ts, 90)) * 1e6, 1),
           "p99_us": round(float(np.percentile(ts, 99)) * 1e6, 1)}
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
