"""Closed-loop drive of the expert on every map type with background traffic, counting
infractions.

Per map: random routes (min 400 m each) driven by the expert until at least `--km` km are
covered. Urban / residential run with 30 vehicles and 15 pedestrians, rural / highway with 12
vehicles. Infractions:
- collisions: collision events involving the ego (id 0) while it moves (>= 0.1 m/s, as the
  leaderboard counts them); `collisions_any` counts every one;
- red lights run: the ego leaving a light-controlled lane into a junction connector while that
  lane's light is RED;
- stop signs missed: the ego leaving a stop-sign lane into a junction connector without having
  been below 0.1 m/s with its front bumper within 8 m of the stop line (or past it);
- blocked: routes abandoned because the ego stood still (< 0.1 m/s) for 60 s.
Prints one JSON object as its last line: {map: {km, routes, collisions, collisions_any,
red_lights, stop_signs, blocked, sim_s, wall_s}}.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from expert.cot import FinalDecision
from expert.policy import Expert
from sim.config import DT, WorldConfig
from sim.route import Route, random_route
from sim.types import LightState
from sim.world import World

TRAFFIC = {"urban": (30, 15), "residential": (30, 15), "rural": (12, 0), "highway": (12, 0)}
STOP_MPS = 0.1
STOP_WINDOW_M = 8.0
BLOCKED_S = 60.0


@dataclass
class Infractions:
    """Infraction counts of a drive and the details of each (for reproducers)."""

    collisions: int = 0
    collisions_any: int = 0
    red_lights: int = 0
    stop_signs: int = 0
    blocked: int = 0
    details: list[str] = field(default_factory=list)

    @property
    def total(self) -> int:
        return self.collisions + self.red_lights + self.stop_signs + self.blocked


class Monitor:
    """Watches one episode step by step: collisions, red lights run, stop signs not stopped at.

    Lanes are tracked by the last lane the ego was projected on (-1 gaps skipped), so a
    transition is counted once, when the ego enters a junction connector."""

    def __init__(self, world: World, out: Infractions):
        self.w, self.out = world, out
        self.lane = world.ego_lane
        self.stopped_at: set[int] = set()  # stop signs stopped at on the current lane

    def after_step(self, events: list) -> None:
        w, lt = self.w, self.w.map.lanes
        for ev in events:
            if 0 in (ev.id_a, ev.id_b):
                self.out.collisions_any += 1
                if ev.speed_a_mps >= STOP_MPS if ev.id_a == 0 else ev.speed_b_mps >= STOP_MPS:
                    self.out.collisions += 1
                    self.out.details.append(f"collision t={w.t:.2f} {ev}")
        lane = w.ego_lane
        if lane >= 0 and lt.stop_sign[lane] >= 0 and w.ego.speed < STOP_MPS:
            sid = int(lt.stop_sign[lane])
            front_s = w.ego_s + w.config.ego.length_m / 2
            if w.map.stop_signs[sid].stop_s - front_s <= STOP_WINDOW_M:
                self.stopped_at.add(sid)
        if lane < 0 or lane == self.lane:
            return
        prev, self.lane = self.lane, lane
        if prev < 0 or lt.junction[prev] >= 0 or lt.junction[lane] < 0:
            return
        # entering a junction connector from an entry lane
        lid, sid = int(lt.light[prev]), int(lt.stop_sign[prev])
        if lid >= 0 and int(w.light_state[lid]) == LightState.RED:
            self.out.red_lights += 1
            self.out.details.append(f"red light t={w.t:.2f} lane {prev} light {lid}")
        if sid >= 0 and sid not in self.stopped_at:
            self.out.stop_signs += 1
            self.out.details.append(f"stop sign t={w.t:.2f} lane {prev} sign {sid}")
        self.stopped_at.clear()


@dataclass
class Drive:
    """One route's outcome: distance driven (m), simulated time (s), final decisions."""

    distance_m: float
    sim_s: float
    decisions: list[FinalDecision]
    max_speed_kmh: float


def drive_route(world: World, route: Route, seed: int, out: Infractions,
                max_s: float | None = None) -> Drive:
    """Reset `world` at the start of `route` and let the expert drive it to its end (or until
    `max_s` s, or until blocked for BLOCKED_S s)."""
    world.reset(seed, route.points[0], float(route.heading[0]))
    expert = Expert(world.map, route)
    mon = Monitor(world, out)
    max_s = max_s if max_s is not None else route.length_m / 3.0 + 60.0
    decisions: list[FinalDecision] = []
    dist, still_s, vmax = 0.0, 0.0, 0.0
    while world.t < max_s and expert.view.i < len(route) - 3:
        control, cot = expert.step(world)
        decisions.append(cot.final_decision)
        x0, y0 = world.ego.x, world.ego.y
        mon.after_step(world.step(*control))
        dist += math.hypot(world.ego.x - x0, world.ego.y - y0)
        vmax = max(vmax, world.ego.speed * 3.6)
        still_s = still_s + DT if world.ego.speed < STOP_MPS else 0.0
        if still_s > BLOCKED_S:
            out.blocked += 1
            out.details.append(f"blocked t={world.t:.2f} at {world.ego.xy.round(1).tolist()}")
            break
    return Drive(dist, world.t, decisions, vmax)


def drive_map(map_name: str, km: float, seed: int = 0, route_m: float = 400.0) -> dict:
    """Drive random routes on `map_name` until `km` km are covered; counts and timing."""
    vehicles, pedestrians = TRAFFIC[map_name]
    world = World(WorldConfig(map=map_name, vehicles_count=vehicles,
                              pedestrians_count=pedestrians))
    rng = np.random.default_rng(seed)
    out = Infractions()
    total_m, sim_s, routes = 0.0, 0.0, 0
    t0 = time.perf_counter()
    while total_m < 1000.0 * km:
        route = random_route(world.map, rng, min(route_m, 1000.0 * km - total_m + 50.0))
        d = drive_route(world, route, seed + 1000 * routes, out)
        total_m += d.distance_m
        sim_s += d.sim_s
        routes += 1
    res = asdict(out)
    res.update(km=round(total_m / 1000.0, 3), routes=routes, sim_s=round(sim_s, 1),
               wall_s=round(time.perf_counter() - t0, 1))
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--km", type=float, default=2.0, help="km per map")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--maps", nargs="*", default=list(TRAFFIC))
    args = ap.parse_args()
    results = {m: drive_map(m, args.km, args.seed) for m in args.maps}
    for m, r in results.items():
        for line in r.pop("details"):
            print(f"{m}: {line}")
    print(json.dumps(results))


if __name__ == "__main__":
    main()
