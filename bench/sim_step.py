"""Simulation step speed: the standard scene against highway-env's highway-v0, in one run.

Standard scene: urban grid (3x3 blocks), 60 vehicles, 30 pedestrians, every junction active
(traffic spread over the whole map), the ego following a route, no sensors. Baseline:
highway-env `highway-v0` with 60 vehicles at simulation_frequency 20, counting simulation
sub-steps. Also times the scene with 240 vehicles (a larger grid, so they fit) against the
same grid with 60. Prints one JSON object as its last line:
steps_per_s, highway_env_steps_per_s, ratio, scaling_240_over_60 (+ context).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import time

import numpy as np

from sim.standard import StandardScene, standard_config


def scene_step_time(vehicles: int, pedestrians: int, steps: int, map_params: dict | None = None,
                    seed: int = 0) -> tuple[float, int]:
    """Seconds per world step (median over blocks of 200 steps, the route follower included)
    and the vehicle count reached."""
    scene = StandardScene(standard_config(vehicles=vehicles, pedestrians=pedestrians,
                                          map_params=map_params), seed)
    for _ in range(200):
        scene.step()
    blocks = []
    for _ in range(max(steps // 200, 1)):
        t0 = time.perf_counter()
        for _ in range(200):
            scene.step()
        blocks.append((time.perf_counter() - t0) / 200)
    return float(np.median(blocks)), len(scene.world.traffic)


def highway_env_substep_time(vehicles: int, env_steps: int) -> float:
    """Seconds per highway-env simulation sub-step of highway-v0 (20 Hz, 1 policy step/s)."""
    import gymnasium as gym
    import highway_env  # noqa: F401  (registers highway-v0)

    env = gym.make("highway-v0", config={"vehicles_count": vehicles, "simulation_frequency": 20,
                                         "policy_frequency": 1, "duration": 10_000})
    env.reset(seed=0)
    sub, elapsed = 0, 0.0
    per_step = 20  # simulation_frequency / policy_frequency
    while sub < env_steps * per_step:
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(1)  # IDLE
        elapsed += time.perf_counter() - t0
        sub += per_step
        if terminated or truncated:
            env.reset()
    env.close()
    return elapsed / sub


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--highway-env-steps", type=int, default=12, help="policy steps (x20)")
    args = ap.parse_args()
    t60, n60 = scene_step_time(60, 30, args.steps)
    hw = highway_env_substep_time(60, args.highway_env_steps)
    big = {"blocks_x": 6, "blocks_y": 6}
    t60b, _ = scene_step_time(60, 30, args.steps // 2, big)
    t240, n240 = scene_step_time(240, 30, args.steps // 2, big)
    out = {
        "steps_per_s": round(1.0 / t60, 1),
        "highway_env_steps_per_s": round(1.0 / hw, 1),
        "ratio": round(hw / t60, 2),
        "scaling_240_over_60": round(t240 / t60b, 2),
        "vehicles": n60, "pedestrians": 30, "vehicles_240_run": n240,
        "ms_per_step": round(1000 * t60, 3),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
