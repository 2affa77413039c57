"""Scenario jobs: the unit of generation, of retry, of resume and of the dataset's splits.

`plan_jobs` turns route specs into one `ScenarioJob` per scenario (file order, so episode
indices are stable); `run_job` runs one: it builds the route's world with the scenario's
weather (the route's weather keyframe nearest the trigger point), cuts the dense route to
start `lead_m` before the trigger with the ego at `start_speed_share` of the lane's limit (at
the route start, from rest, for scenarios that place the ego, e.g. ParkingExit), runs the
expert through `scenarios.runner.run_route` with only that scenario (and only the criteria that
end a route: a dataset records no infractions), and records the 2 Hz samples of its window
(dataset.record). Everything drawn comes from the job's seed, a function of the config's seed
and the scenario id, so one job gives the same rows wherever and whenever it runs.
"""

from __future__ import annotations

import math
import resource
import time
import zlib
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from dataset.config import GenerateConfig
from dataset.record import SampleRecorder
from dataset.schema import CLASS_FIELDS
from expert.driver import ExpertDriver
from expert.shadow import ShadowExpert
from scenarios.criteria import CriteriaConfig
from scenarios.driver_spec import make_eval_driver
from scenarios.metrics import LEFT_OUT_KEY
from scenarios.registry import Scenario, make_scenario, route_arc
from scenarios.route_file import RouteSpec, dense_route, scenarios_on_route
from scenarios.runner import run_route
from sim.config import WorldConfig
from sim.route import Route
from sim.sensors.weather import PRESETS, Weather, time_of_day
from sim.world import World, get_map


@dataclass(frozen=True)
class ScenarioJob:
    """One scenario of one route. scenario_id "<route id>.<k>.<type>" (k: the scenario's index
    in the route's file order), episode_index: its index in the plan."""

    scenario_id: str
    episode_index: int
    route_set: str
    route: RouteSpec
    scenario_index: int

    @property
    def scenario(self):
        return self.route.scenarios[self.scenario_index]


def job_seed(cfg: GenerateConfig, scenario_id: str) -> int:
    """The seed of a job: the config's seed and the scenario id, nothing else."""
    return int(zlib.crc32(f"{cfg.seed}:{scenario_id}".encode()) & 0x7FFFFFFF)


def plan_jobs(routes: list[RouteSpec], route_set: str) -> list[ScenarioJob]:
    """One job per scenario of each route, in file order."""
    jobs = []
    for r in routes:
        for k, s in enumerate(r.scenarios):
            jobs.append(ScenarioJob(f"{r.id}.{k:02d}.{s.type}", len(jobs), route_set, r, k))
    return jobs


def weather_name(w: Weather) -> str:
    """The CARLA preset name of a weather, "custom" when it is none of them."""
    return next((name for name, p in PRESETS.items() if p == w), "custom")


def _segment(route: Route, start: int) -> Route:
    return Route(route.points[start:], route.options[start:], route.lanes[start:],
                 route.s[start:], route.heading[start:])


@dataclass(frozen=True)
class JobResult:
    """What a finished job reports: the scenario row of meta/scenarios.parquet (without the
    split), the recorded table, class counts (field -> class -> samples) for the splits,
    simulated s, wall s and the worker's peak RSS (bytes)."""

    meta: dict
    table: pa.Table
    counts: dict[str, dict[int, int]]
    sim_s: float
    wall_s: float
    peak_rss_bytes: int


def class_counts(table: pa.Table) -> dict[str, dict[int, int]]:
    """field -> class value -> number of rows, for every CoT classification field."""
    out: dict[str, dict[int, int]] = {}
    for name in CLASS_FIELDS:
        vals, counts = np.unique(np.asarray(table.column(name).to_numpy(zero_copy_only=False),
                                            np.int64), return_counts=True)
        out[name] = {int(v): int(c) for v, c in zip(vals, counts, strict=True)}
    return out


def job_driver(cfg: GenerateConfig, seed: int):
    """Who drives a job: the expert, or `cfg.driver` with the expert in shadow labelling
    (expert.shadow.ShadowExpert, the segments drawn from the job's seed)."""
    if cfg.driver == "expert":
        return ExpertDriver()
    return ShadowExpert(make_eval_driver(cfg.driver, cfg.driver_config), beta=cfg.beta,
                        seed=seed, label="expert")


def run_job(job: ScenarioJob, cfg: GenerateConfig) -> JobResult:
    """Run one scenario job (module docstring). Raises ValueError when the scenario's trigger
    point is off its route or its type is unknown."""
    t0 = time.perf_counter()
    spec, seed = job.route, job_seed(cfg, job.scenario_id)
    map_name, map_seed, map_params = spec.map_spec()
    dense = dense_route(spec, get_map(WorldConfig(map=map_name, map_seed=map_seed,
                                                  map_params=map_params)))
    placed, _ = scenarios_on_route(spec, dense)
    mine = [p for p in placed if p.scenario is job.scenario]
    if not mine:
        raise ValueError(f"{job.scenario_id}: trigger point is off the route")
    arc = route_arc(dense)
    trigger_i = mine[0].index
    later = [float(arc[p.index]) for p in placed if p.index > trigger_i]
    keyframes = sorted(spec.weathers, key=lambda f: f[0])
    pct = 100.0 * float(arc[trigger_i]) / max(float(arc[-1]), 1e-9)
    weather = (min(keyframes, key=lambda f: abs(f[0] - pct))[1] if keyframes else Weather())
    s = job.scenario
    x, y, _z, yaw_deg = s.trigger_point
    scenario = make_scenario(s.type, s.name, (x, y, math.radians(yaw_deg)),
                             {k: v.plain() for k, v in s.params.items()})
    places_ego = type(scenario).start_pose is not Scenario.start_pose
    start = 0 if places_ego else int(np.searchsorted(arc, arc[trigger_i] - cfg.lead_m))
    route = _segment(dense, start)
    config = WorldConfig(map=map_name, map_seed=map_seed, map_params=map_params,
                         vehicles_count=cfg.vehicles, pedestrians_count=cfg.pedestrians,
                         weather=weather)
    next_arc = (min(later) - float(arc[start])) if later else math.inf
    rec = SampleRecorder(cfg, scenario, next_arc, seed)
    world = World(config)
    limit_mps = float(world.map.lanes.speed_limit[int(route.lanes[0])])
    share = cfg.start_speed_share
    if cfg.start_speed_random:
        share *= float(np.random.default_rng([seed, 3]).uniform())
    res = run_route(config, route, job_driver(cfg, seed), seed, [scenario], route_id=str(spec.id),
                    max_s=cfg.trigger_timeout_s + cfg.record_s + 1.0, world=world, on_step=rec,
                    criteria_config=CriteriaConfig(infractions=False),
                    start_speed=share * limit_mps)
    table = rec.table(job.scenario_id, job.episode_index)
    meta = {"scenario_id": job.scenario_id, "episode_index": job.episode_index,
            "type": s.type, "name": s.name, "route_id": str(spec.id),
            "route_set": job.route_set, "town": spec.town, "map": map_name,
            "map_seed": int(map_seed), "weather": weather_name(weather),
            "time_of_day": time_of_day(weather), "seed": seed, "frames": table.num_rows,
            "termination": rec.status or res.termination,
            "left_out_reason": "; ".join(x["reason"] for x in
                                         res.results.get(LEFT_OUT_KEY, []))}
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return JobResult(meta, table, class_counts(table), res.ticks * world.dt,
                     time.perf_counter() - t0, rss)


__all__ = ["JobResult", "ScenarioJob", "class_counts", "job_driver", "job_seed", "plan_jobs",
           "run_job",
           "weather_name"]
