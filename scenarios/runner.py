"""The route runner: drives one dense route at 20 Hz with any `Driver`, evaluates the criteria
(scenarios.criteria), scores the route (scenarios.metrics) and writes a run log.

Drivers follow one small protocol (`Driver`): `reset(world_map, route)` once, then
`step(world) -> (throttle, steer, brake)` each tick (throttle / brake in [0, 1], steer in
[-1, 1]); a driver may expose `last_cot` (an object with `final_decision`), which the log keeps.
Built-in drivers are resolved by name through import strings (`DRIVERS`), so this package
never imports `expert`: "expert" -> expert.driver:ExpertDriver, "follower" -> FollowerDriver
(sim.follower.RouteFollower, which ignores lights and stop signs), "idm" ->
scenarios.drivers:IDMDriver (pure pursuit + IDM behind the vehicle ahead, the naive baseline).
Any "module:Class" string works too. `run_spec` runs one route of a route file (its town, dense
route, scenarios and weather keyframes).

Tick order (the replay repeats it): `World.reset(seed, route start, route heading, route)`, each
scenario's `setup(world, route)`, then per tick: each scenario's `tick(world)`, the driver's
`step(world)`, `World.step(*control)`, the criteria's `update(world, events)`; the run ends on a
termination (completed / route_dev / vehicle_blocked / route_timeout) or at `max_s` (max_time).

Route weather: with `weathers` ((route percentage, Weather) keyframes, a RouteSpec's), the
runner sets `world.weather = weather_at(weathers, route completion %)` after the reset and after
every tick's criteria update, as leaderboard's RouteWeatherBehavior interpolates the route's
weather along route_percentage (no randomness; the actor digests do not depend on it).
`drivecot-run` uses the route file's keyframes unless `--weather PRESET` is given.

Run log (`run_log.npz`, numpy savez_compressed; T ticks, T + 1 snapshots: after the reset and
after every step; N the most actors in any snapshot):
  meta: JSON str {"schema": "drivecot.runlog/1", "config": WorldConfig as a dict, "seed",
        "route_id", "town", "driver", "dt", "ticks", "termination", "scenarios": [names]
        of the scenarios that ran, "scenario_specs": [make_scenario kwargs] of those from the
        registry (replay rebuilds them), "start": [x, y, heading] of the ego, "weathers": the
        weather keyframes as [[pct, {Weather fields}], ...] or null}
  route_points (M, 2) f8, route_options (M,) i8, route_lanes (M,) i8, route_s (M,) f8,
  route_heading (M,) f8: the dense route;
  controls (T, 3) f8 throttle / steer / brake exactly as passed to `World.step`;
  digests (T + 1,) str: `ActorTable.digest()` of each snapshot;
  actor_count (T + 1,) i4; actor_id (T + 1, N) i8 (-1 padding); actor_kind (T + 1, N) i1
  (-1 padding); actor_xy (T + 1, N, 2) f4 m; actor_heading (T + 1, N) f4 rad;
  actor_speed (T + 1, N) f4 m/s: the compact actor table per snapshot;
  decisions (T,) str: the driver's CoT final decision name per tick ("" when none);
  route_pct (T + 1,) f8: route completion (%) at each snapshot (what the weather follows).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from scenarios.criteria import AGENT_CRASHED, MAX_TIME, Criteria, CriteriaConfig, Infraction
from scenarios.deadline import LEADERBOARD_TIMEOUT_S, Watchdog
from scenarios.evaluation import scenario_type
from scenarios.metrics import DRIVER_STATS_KEY, route_results
from sim.config import WorldConfig
from sim.follower import RouteFollower
from sim.map import Map
from sim.route import Route
from sim.sensors.weather import Weather, weather_at
from sim.world import World

Keyframes = Sequence[tuple[float, Weather]]
StepHook = Callable[[World, "Driver", Sequence["Scenario"], tuple[float, float, float]], None]

LOG_SCHEMA = "drivecot.runlog/1"
LOG_NAME = "run_log.npz"
RESULTS_NAME = "results.json"
ROUTE_VEHICLES = 30  # background traffic of a route run (drivecot-run / -eval / -generate)
ROUTE_PEDESTRIANS = 15
STOPPED = "stopped"  # termination when the step hook ends the run


@runtime_checkable
class Driver(Protocol):
    """What the runner drives with. `last_cot` (optional attribute) is the CoT of the last step."""

    def reset(self, world_map: Map, route: Route) -> None: ...

    def step(self, world) -> tuple[float, float, float]: ...


class Scenario(Protocol):
    """What the runner needs of a scenario (scenarios.registry's types follow it)."""

    def setup(self, world, route: Route) -> None: ...

    def tick(self, world) -> None: ...

    @property
    def timed_out(self) -> bool: ...


class FollowerDriver:
    """sim.follower.RouteFollower as a driver (ignores lights and stop signs)."""

    name = "follower"

    def __init__(self) -> None:
        self.follower: RouteFollower | None = None

    def reset(self, world_map: Map, route: Route) -> None:
        self.follower = RouteFollower(route)

    def step(self, world) -> tuple[float, float, float]:
        assert self.follower is not None, "FollowerDriver.step before reset"
        return self.follower.drive(world)


DRIVERS: dict[str, str] = {"expert": "expert.driver:ExpertDriver",
                           "follower": "scenarios.runner:FollowerDriver",
                           "idm": "scenarios.drivers:IDMDriver"}


def make_driver(name: str) -> Driver:
    """A driver by built-in name (`DRIVERS`) or "package.module:Class" import string."""
    target = DRIVERS.get(name, name)
    if ":" not in target:
        raise ValueError(f"unknown driver {name!r}; built-in: {sorted(DRIVERS)} "
                         f"or a 'module:Class' string")
    mod, attr = target.split(":", 1)
    cls = getattr(importlib.import_module(mod), attr)
    driver = cls()
    if not isinstance(driver, Driver):
        raise TypeError(f"{target} does not follow the Driver protocol (reset, step)")
    return driver


@dataclass(frozen=True)
class RunResult:
    """One route run: the results.json object, the infractions, the termination reason, the
    per-snapshot digests (T + 1) and where the files went (None when not written)."""

    results: dict
    infractions: tuple[Infraction, ...]
    termination: str
    digests: tuple[str, ...]
    ticks: int
    log_path: Path | None = None
    results_path: Path | None = None


def config_to_dict(config: WorldConfig) -> dict:
    """A WorldConfig as plain JSON-able data (nested traffic / ego configs as dicts); the
    inverse is `WorldConfig.from_dict`."""
    return json.loads(json.dumps(dataclasses.asdict(config)))


class _Recorder:
    """Collects the per-snapshot log columns."""

    def __init__(self) -> None:
        self.digests: list[str] = []
        self.tables: list[tuple[np.ndarray, ...]] = []
        self.route_pct: list[float] = []

    def snap(self, world, route_pct: float) -> None:
        a = world.actors()
        self.route_pct.append(float(route_pct))
        self.digests.append(a.digest())
        self.tables.append((a.id.copy(), a.kind.astype(np.int8), a.xy.astype(np.float32),
                            a.heading.astype(np.float32), a.speed.astype(np.float32)))

    def arrays(self) -> dict[str, np.ndarray]:
        n = max((len(t[0]) for t in self.tables), default=0)
        k = len(self.tables)
        out = {"actor_count": np.array([len(t[0]) for t in self.tables], np.int32),
               "actor_id": np.full((k, n), -1, np.int64),
               "actor_kind": np.full((k, n), -1, np.int8),
               "actor_xy": np.zeros((k, n, 2), np.float32),
               "actor_heading": np.zeros((k, n), np.float32),
               "actor_speed": np.zeros((k, n), np.float32)}
        for i, (ids, kind, xy, head, speed) in enumerate(self.tables):
            m = len(ids)
            out["actor_id"][i, :m] = ids
            out["actor_kind"][i, :m] = kind
            out["actor_xy"][i, :m] = xy
            out["actor_heading"][i, :m] = head
            out["actor_speed"][i, :m] = speed
        return out


def prog() -> str:
    """The command running (drivecot-run, drivecot-eval, drivecot-generate: a pool worker
    has its parent's argv), for messages."""
    return Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "drivecot-run"


def _decision(driver: Driver) -> str:
    cot = getattr(driver, "last_cot", None)
    fd = getattr(cot, "final_decision", None) if cot is not None else None
    if fd is None:
        return ""
    return str(getattr(fd, "name", fd)).lower()


def write_log(path: Path, meta: dict, route: Route, controls: np.ndarray, rec: _Recorder,
              decisions: list[str]) -> None:
    """Write the run log (format in the module docstring)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        path, meta=np.array(json.dumps(meta)),
        route_points=np.asarray(route.points, np.float64),
        route_options=np.asarray(route.options, np.int64),
        route_lanes=np.asarray(route.lanes, np.int64), route_s=np.asarray(route.s, np.float64),
        route_heading=np.asarray(route.heading, np.float64),
        controls=controls.reshape(-1, 3), digests=np.array(rec.digests, dtype="<U64"),
        decisions=np.array(decisions, dtype="<U32"),
        route_pct=np.array(rec.route_pct, np.float64), **rec.arrays())


def run_route(world_config: WorldConfig, route: Route, driver: Driver, seed: int,
              scenarios: Sequence[Scenario] = (), max_s: float | None = None,
              criteria_config: CriteriaConfig | None = None, route_id: str = "",
              town: str = "", out_dir: Path | str | None = None,
              world: World | None = None, driver_name: str | None = None,
              weathers: Keyframes | None = None,
              on_step: StepHook | None = None, start_speed: float = 0.0,
              left_out: Sequence[dict] = (),
              driver_timeout_s: float | None = LEADERBOARD_TIMEOUT_S) -> RunResult:
    """Run `route` with `driver` from `seed` (tick order in the module docstring).

    max_s: a hard cap on simulated time (s; termination "max_time"), on top of the route
    timeout of the criteria. out_dir: where `results.json` and `run_log.npz` go (nothing is
    written when None). world: reuse a World built for `world_config` (its map is cached
    anyway). weathers: the route's weather keyframes (module docstring); None or empty keeps
    the config's weather all along. on_step: called each tick after the driver's step and
    before `World.step`, with (world, driver, scenarios, control): the world is then in the
    state the driver decided on (what a dataset records); a true return ends the run there
    (termination "stopped", that tick not stepped). start_speed: the ego's speed at the reset
    (m/s, along its heading; 0 when a scenario places the ego). left_out: scenarios of the
    route already left out before the run ({"name", "type", "reason"}: `route_scenarios`);
    those that cannot be placed in the world join them, in results.json's
    "scenarios_left_out" (and on stderr). driver_timeout_s: the watchdog on the driver's reset
    and each step (scenarios.deadline; None: none). A driver that raises or times out ends
    the route as the leaderboard ends an agent that crashed: termination "agent_crashed",
    scored on what it drove so far, the error in results.json's "failure_message"."""
    t_wall = time.perf_counter()
    left_out = list(left_out)

    def leave_out(sc, e: ValueError) -> None:
        print(f"{prog()}: route {route_id}: scenario left out: {e}", file=sys.stderr)
        left_out.append({"name": str(getattr(sc, "name", type(sc).__name__)),
                         "type": scenario_type(sc), "reason": str(e)})

    world = world or World(world_config)
    start_xy, start_h = np.asarray(route.points[0], float), float(route.heading[0])
    placeable = []
    for sc in scenarios:  # a scenario may place the ego (ParkingExit starts it parked)
        try:
            pose = getattr(sc, "start_pose", lambda w, r: None)(world, route)
        except ValueError as e:  # left out, as one that cannot be set up below
            leave_out(sc, e)
            continue
        placeable.append(sc)
        if pose is not None:
            start_xy, start_h = np.asarray(pose[0], float), float(pose[1])
            start_speed = 0.0
    world.reset(seed, start_xy, start_h, float(start_speed), route=route)
    kept = []
    for sc in placeable:  # one scenario that cannot be placed does not end the run
        try:
            sc.setup(world, route)
            kept.append(sc)
        except ValueError as e:
            leave_out(sc, e)
    scenarios = kept
    noise_rng = np.random.default_rng(seed)
    watchdog = Watchdog(driver_timeout_s)
    failure = ""  # why the driver failed, as the leaderboard's crash message

    def driver_failed(e: Exception) -> str:
        nonlocal failure
        failure = f"{type(e).__name__}: {e}"
        print(f"{prog()}: route {route_id}: the driver failed at t = {world.t:.2f} s: "
              f"{failure}", file=sys.stderr)
        return AGENT_CRASHED

    reason = ""
    try:
        with watchdog.watch("the driver's reset (its set-up)"):
            driver.reset(world.map, route)
    except Exception as e:  # an agent that cannot be set up: scored, as the leaderboard does
        reason = driver_failed(e)
    crit = Criteria.build(world, route, scenarios, criteria_config)
    keyframes = sorted(weathers or (), key=lambda f: f[0])

    def follow_weather() -> None:
        if keyframes:
            world.weather = weather_at(keyframes, crit.progress.rc_pct)

    follow_weather()
    rec = _Recorder()
    rec.snap(world, crit.progress.rc_pct)
    controls: list[tuple[float, float, float]] = []
    decisions: list[str] = []
    while not reason:
        if max_s is not None and world.t >= max_s - 1e-9:
            reason = MAX_TIME
            break
        for sc in scenarios:
            sc.tick(world)
        try:
            with watchdog.watch("the driver's step"):
                throttle, steer, brake = (float(v) for v in driver.step(world))
        except Exception as e:  # the agent crashed or timed out: the route ends, scored
            reason = driver_failed(e)
            break
        for sc in scenarios:  # ControlLoss perturbs the ego's controls
            noise = getattr(sc, "control_noise", None)
            if noise is not None:
                d_throttle, d_steer = noise(noise_rng)
                throttle = min(max(throttle + d_throttle, 0.0), 1.0)
                steer = min(max(steer + d_steer, -1.0), 1.0)
        if on_step is not None and on_step(world, driver, scenarios, (throttle, steer, brake)):
            reason = STOPPED
            break
        controls.append((throttle, steer, brake))
        decisions.append(_decision(driver))
        events = world.step(throttle, steer, brake)
        reason = crit.update(world, events)
        follow_weather()
        rec.snap(world, crit.progress.rc_pct)
    watchdog.close()
    crit.finish(world)
    infractions = crit.infractions
    name = driver_name or getattr(driver, "name", type(driver).__name__)
    results = route_results(route_id, town, seed, name, infractions, crit.progress.rc_pct,
                            reason, world.t, time.perf_counter() - t_wall, len(controls),
                            crit.progress.length_m, crit.progress.driven_m, left_out, failure)
    stats = getattr(driver, "stats", None)
    if callable(stats):
        results[DRIVER_STATS_KEY] = {str(k): int(v) for k, v in stats().items()}
    log_path = results_path = None
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        meta = {"schema": LOG_SCHEMA, "config": config_to_dict(world.config), "seed": int(seed),
                "route_id": str(route_id), "town": str(town), "driver": name,
                "dt": world.dt, "ticks": len(controls), "termination": reason,
                "scenarios": [str(getattr(sc, "name", type(sc).__name__)) for sc in scenarios],
                "scenario_specs": [sc.to_spec() for sc in scenarios if hasattr(sc, "to_spec")],
                "start": [float(start_xy[0]), float(start_xy[1]), start_h],
                "weathers": ([[float(p), dataclasses.asdict(w)] for p, w in keyframes]
                             if keyframes else None)}
        log_path = out / LOG_NAME
        write_log(log_path, meta, route, np.array(controls, np.float64), rec, decisions)
        results_path = out / RESULTS_NAME
        results_path.write_text(json.dumps(results, indent=1))
    return RunResult(results, tuple(infractions), reason, tuple(rec.digests), len(controls),
                     log_path, results_path)


def _town_config(town: str, vehicles: int, pedestrians: int, weather: str | Weather | None
                 ) -> tuple[WorldConfig, Any]:
    from scenarios.route_file import town_map  # lazy: written alongside

    m, map_seed, params = town_map(town)
    name = m if isinstance(m, str) else m.name
    kw: dict[str, Any] = {"map": name, "map_seed": int(map_seed), "map_params": dict(params or {}),
                          "vehicles_count": vehicles, "pedestrians_count": pedestrians}
    if weather:
        kw["weather"] = weather
    return WorldConfig(**kw), m


def route_scenarios(spec, route: Route) -> tuple[list, list[dict]]:
    """The scenario objects of a route spec: those whose trigger lies on the dense route (the
    leaderboard's 2 m / 10 degree rule), built from the registry; and the others, left out
    ({"name", "type", "reason"} each, also reported on stderr)."""
    from scenarios.registry import make_scenario  # lazy: keeps `run_route` free of types
    from scenarios.route_file import scenarios_on_route

    placed, dropped = scenarios_on_route(spec, route)
    left_out = [{"name": d.scenario.name, "type": d.scenario.type, "reason": d.reason}
                for d in dropped]
    out = []
    for p in placed:
        s = p.scenario
        x, y, _z, yaw_deg = s.trigger_point
        params = {k: v.plain() for k, v in s.params.items()}
        try:
            out.append(make_scenario(s.type, s.name, (x, y, math.radians(yaw_deg)), params))
        except ValueError as e:  # a type this project does not run (e.g. overtaking ones)
            left_out.append({"name": s.name, "type": s.type, "reason": str(e)})
    for x in left_out:
        print(f"{prog()}: route {spec.id}: scenario {x['name']!r} left out: {x['reason']}",
              file=sys.stderr)
    return out, left_out


class TownError(ValueError):
    """A route's town names no map this simulator builds."""


def run_spec(spec, driver: Driver, seed: int = 0, out_dir: Path | str | None = None, *,
             vehicles: int = ROUTE_VEHICLES, pedestrians: int = ROUTE_PEDESTRIANS,
             weather: str | None = None,
             criteria_config: CriteriaConfig | None = None, max_s: float | None = None,
             driver_name: str | None = None, on_step: StepHook | None = None,
             route_id: str | None = None,
             driver_timeout_s: float | None = LEADERBOARD_TIMEOUT_S) -> RunResult:
    """Run one route of a route file (a scenarios.route_file.RouteSpec) with `driver`: its
    town with `vehicles` / `pedestrians` of background traffic, its dense route, the scenarios
    whose triggers lie on it (`route_scenarios`) and its weather keyframes unless `weather`
    (a preset name) is given for the whole run. route_id: the id its results carry (default
    the spec's). The rest as `run_route`; TownError when the town is unknown."""
    from scenarios.route_file import dense_route  # lazy: written alongside

    keyframes = None if weather else (list(spec.weathers) or None)
    start_weather = weather_at(keyframes, 0.0) if keyframes else weather
    try:
        config, _ = _town_config(spec.town, vehicles, pedestrians, start_weather)
    except (KeyError, ValueError) as e:
        raise TownError(f"route {spec.id}: town {spec.town!r}: {e}") from None
    world = World(config)
    route = dense_route(spec, world.map)
    scenarios, left_out = route_scenarios(spec, route)
    return run_route(config, route, driver, seed, scenarios, max_s=max_s, left_out=left_out,
                     criteria_config=criteria_config,
                     route_id=str(spec.id) if route_id is None else route_id, town=str(spec.town),
                     out_dir=out_dir, world=world, driver_name=driver_name, weathers=keyframes,
                     on_step=on_step, driver_timeout_s=driver_timeout_s)


def main(argv: list[str] | None = None) -> int:
    """`drivecot-run --routes FILE --route-id ID --driver expert --out DIR`."""
    ap = argparse.ArgumentParser(prog="drivecot-run", description="Run one route of a route "
                                 "file with a driver; write results.json and run_log.npz.")
    ap.add_argument("--routes", type=Path, required=True, help="Leaderboard-2.0 route XML")
    ap.add_argument("--route-id", required=True)
    ap.add_argument("--driver", default="expert",
                    help=f"one of {sorted(DRIVERS)} or 'module:Class'")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-s", type=float, default=None, help="cap on simulated time (s)")
    ap.add_argument("--vehicles", type=int, default=ROUTE_VEHICLES)
    ap.add_argument("--pedestrians", type=int, default=ROUTE_PEDESTRIANS)
    ap.add_argument("--weather", default=None,
                    help="weather preset for the whole run (default: the route's weather "
                         "keyframes, interpolated along the route)")
    ap.add_argument("--blocked-s", type=float, default=180.0)
    a = ap.parse_args(argv)
    from scenarios.route_file import read_routes  # lazy: written alongside

    specs = read_routes(a.routes)
    spec = next((s for s in specs if str(s.id) == str(a.route_id)), None)
    if spec is None:
        ap.error(f"route id {a.route_id!r} not in {a.routes} (ids: {[s.id for s in specs]})")
    try:
        res = run_spec(spec, make_driver(a.driver), a.seed, a.out, vehicles=a.vehicles,
                       pedestrians=a.pedestrians, weather=a.weather,
                       criteria_config=CriteriaConfig(blocked_s=a.blocked_s), max_s=a.max_s,
                       driver_name=a.driver)
    except TownError as e:
        print(f"drivecot-run: {e}", file=sys.stderr)
        return 2
    print(json.dumps({"route_id": res.results["route_id"], **res.results["scores"],
                      "termination": res.termination, "ticks": res.ticks,
                      "results": str(res.results_path), "log": str(res.log_path)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
