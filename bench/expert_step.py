"""Expert step cost on the standard scene of bench/sim_step.py with the ego driven by the expert.

Urban grid, 60 vehicles, 30 pedestrians spread over the map, every actor within 50 m forecast.
Prints one JSON object as its last line: expert_step_ms (median per 20 Hz step),
sim_plus_expert_steps_per_s, real_time_factor (simulated / wall time), and context.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import time

import numpy as np

from expert.policy import Expert
from sim.config import DT
from sim.route import random_route
from sim.standard import standard_config
from sim.world import World


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    world = World(standard_config())
    rng = np.random.default_rng(args.seed)
    route = random_route(world.map, rng, 600.0)
    world.reset(args.seed, route.points[0], float(route.heading[0]))
    expert = Expert(world.map, route)
    expert_s, forecast_n = [], []
    t_all = time.perf_counter()
    for _ in range(args.steps):
        if expert.view.i >= len(route) - 5:  # route done: a new one from here
            route = random_route(world.map, rng, 600.0)
            world.reset(args.seed + world.steps, route.points[0], float(route.heading[0]))
            expert = Expert(world.map, route)
        t0 = time.perf_counter()
        control, cot = expert.step(world)
        expert_s.append(time.perf_counter() - t0)
        forecast_n.append(len(cot.perception_kind))
        world.step(*control)
    wall = time.perf_counter() - t_all
    out = {
        "expert_step_ms": round(1000 * float(np.median(expert_s)), 3),
        "expert_step_p90_ms": round(1000 * float(np.percentile(expert_s, 90)), 3),
        "sim_plus_expert_steps_per_s": round(args.steps / wall, 1),
        "real_time_factor": round(args.steps * DT / wall, 2),
        "actors_within_50m_mean": round(float(np.mean(forecast_n)), 1),
        "steps": args.steps,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
