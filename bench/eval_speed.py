"""Closed-loop evaluation speed: wall seconds per simulated km for the expert and for an agent on
two routes of the built-in eval set, one worker (inline), through drivecot-eval's `evaluate`
(world and map build, scenarios, criteria, run logs included; no video).

    python bench/eval_speed.py [--agent file:examples/leaderboard_agent.py | ckpt:RUN/best.pt]
                               [--routes eval] [--route-ids eval-3-000 eval-3-001]

Issue 8 measures the trained `cpu-small` agent: pass its checkpoint (`--agent
ckpt:RUN/best.pt`, made by drivecot-train; no weights ship with the project). Without one the
agent is the example leaderboard agent (examples/leaderboard_agent.py: one 320 x 160 front
camera, GNSS, IMU, speedometer), named in the "agent" key. Last line, one JSON object:
expert_s_per_km, agent_s_per_km (wall s / km driven), expert_real_time_factor,
agent_real_time_factor (simulated s / wall s), the km and simulated s of each, their mean DS,
and the routes.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import io
import json
import tempfile
import time
from pathlib import Path

from agent.evaluate import evaluate, load_routes

EXAMPLE_AGENT = "file:" + str(Path(__file__).resolve().parents[1] / "examples"
                              / "leaderboard_agent.py")


def timed(specs, agent: str, out: Path) -> dict:
    """Evaluate `agent` on `specs`, one worker: wall s, simulated s, km, mean DS."""
    t0 = time.perf_counter()
    s = evaluate(specs, agent, out, "bench", workers=1, stream=io.StringIO())
    wall = time.perf_counter() - t0
    g = s["global"]
    if s["failed"]:
        raise SystemExit(f"eval_speed: {agent} failed on {[f['route_id'] for f in s['failed']]}")
    return {"wall_s": wall, "sim_s": g["duration_s"], "km": g["km_driven"], "DS": g["DS"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--agent", default=EXAMPLE_AGENT, help="drivecot-eval --agent value")
    ap.add_argument("--routes", default="eval")
    ap.add_argument("--route-ids", nargs="+", default=None, help="default: the first two")
    a = ap.parse_args()
    specs = load_routes(a.routes)
    specs = [s for s in specs if str(s.id) in a.route_ids] if a.route_ids else specs[:2]
    with tempfile.TemporaryDirectory() as tmp:
        runs = {name: timed(specs, agent, Path(tmp) / name)
                for name, agent in (("expert", "expert"), ("agent", a.agent))}
    out: dict = {"routes": [str(s.id) for s in specs], "workers": 1,
                 "agent": (f"{a.agent} (the example leaderboard agent: one 320x160 front "
                           "camera, GNSS, IMU, speedometer)") if a.agent == EXAMPLE_AGENT
                 else a.agent}
    for name, r in runs.items():
        out[f"{name}_s_per_km"] = round(r["wall_s"] / max(r["km"], 1e-9), 2)
        out[f"{name}_real_time_factor"] = round(r["sim_s"] / r["wall_s"], 2)
        out[f"{name}_km"] = round(r["km"], 3)
        out[f"{name}_sim_s"] = round(r["sim_s"], 1)
        out[f"{name}_DS"] = round(r["DS"], 2)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
