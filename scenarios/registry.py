"""The scenario registry: the Leaderboard 2.0 scenario types by name, their base class, trigger
logic, timeouts and the recording windows of datasets.

A scenario is built from its route-file entry (name, trigger point, parameters), then
`setup(world, route)` once after `World.reset` (it spawns its actors relative to the trigger
point projected on the route) and `tick(world)` once per 20 Hz step, after `World.step`.
It starts (`triggered`) when the ego comes within `TRIGGER_M` m along the route of the trigger
point, ends (`finished`) when the ego has driven past its end point, and times out
(`timed_out`, also `finished`) when it runs longer than its `timeout_s` parameter (obstacle and
flow scenarios, 240 s by default, as in the leaderboard).
"""

from __future__ import annotations

import importlib
import zlib
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from sim.route import Route

SCENARIOS: dict[str, type[Scenario]] = {}
TYPE_MODULES = ("scenarios.types_vehicles", "scenarios.types_crossing", "scenarios.types_flows")
TRIGGER_M = 5.0  # the ego starts a scenario this close (along the route) to its trigger point
TRIGGER_LATERAL_M = 6.0  # ... when it is at most this far from the route
RECORD_S = 20.0  # a dataset's recording window after a trigger, simulated s
FLOW_TIMEOUT_S = 240.0


def register(name: str) -> Callable[[type[Scenario]], type[Scenario]]:
    """Class decorator: register a scenario type under `name`; a duplicate name raises."""

    def wrap(cls: type[Scenario]) -> type[Scenario]:
        if name in SCENARIOS:
            raise ValueError(f"scenario type {name!r} is already registered "
                             f"({SCENARIOS[name].__module__}.{SCENARIOS[name].__qualname__})")
        cls.TYPE = name
        SCENARIOS[name] = cls
        return cls

    return wrap


def load_types() -> dict[str, type[Scenario]]:
    """Import the modules that define the scenario types; returns the filled registry."""
    for mod in TYPE_MODULES:
        importlib.import_module(mod)
    return SCENARIOS


def make_scenario(type_name: str, name: str, trigger_point: tuple[float, float, float],
                  params: dict[str, Any] | None = None) -> Scenario:
    """Build a scenario of a registered type; an unknown type raises naming it."""
    types = load_types()
    if type_name not in types:
        raise ValueError(f"unknown scenario type {type_name!r}")
    return types[type_name](name, trigger_point, params)


def recording_windows(trigger_times: list[float], route_end_t: float
                      ) -> list[tuple[float, float]]:
    """Dataset recording windows (start s, end s): from each trigger time, `RECORD_S` s of
    simulated time or until the next scenario's trigger, never past `route_end_t` (s)."""
    times = sorted(float(t) for t in trigger_times)
    out = []
    for k, t in enumerate(times):
        nxt = times[k + 1] if k + 1 < len(times) else None
        _, end = window(t, nxt)
        out.append((t, min(end, float(route_end_t))))
    return out


def window(t_trigger: float, next_trigger_t: float | None = None) -> tuple[float, float]:
    """One recording window (start s, end s): `RECORD_S` s after `t_trigger`, cut at the next
    trigger time when there is one."""
    end = t_trigger + RECORD_S
    if next_trigger_t is not None:
        end = min(end, float(next_trigger_t))
    return float(t_trigger), float(end)


def route_arc(route: Route) -> np.ndarray:
    """Cumulative arc length (M,) m along the route points."""
    seg = np.linalg.norm(np.diff(route.points, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


class Scenario:
    """Base class of every scenario type.

    Subclasses set `PARAMS` (name -> default; SI units: m, m/s, s; intervals as (from, to)),
    `END_M` (the scenario ends when the ego is this far past the trigger point along the route)
    and `TIMEOUT` (whether the type has a `timeout_s` parameter), and override the hooks
    `spawn` (at setup), `start` (at the trigger) and `update` (each step while running).

    Attributes once set up: `route`, `arc` (M,) route arc length m, `trigger_index` (route
    point nearest the trigger), `trigger_arc` m, `trigger_lane`, `trigger_s` m, `ego_index`
    (route point nearest the ego), `ego_arc` m, `t_trigger` s (None before the trigger),
    `actors` (ids this scenario spawned), `rng`.
    """

    TYPE: ClassVar[str] = ""
    PARAMS: ClassVar[dict[str, Any]] = {}
    END_M: ClassVar[float] = 60.0
    TIMEOUT: ClassVar[bool] = False

    def __init__(self, name: str, trigger_point: tuple[float, float, float],
                 params: dict[str, Any] | None = None):
        """name: the route file's scenario name; trigger_point (x m, y m, yaw rad); params:
        overrides of `defaults()` (an unknown name raises ValueError naming it)."""
        self.name = name
        tp = tuple(float(v) for v in trigger_point)
        if len(tp) != 3:
            raise ValueError(f"scenario {name!r}: trigger_point must be (x, y, yaw), got {tp}")
        self.trigger_point = tp
        merged = self.defaults()
        for k, v in (params or {}).items():
            if k not in merged:
                raise ValueError(f"scenario {name!r} ({self.TYPE}): unknown parameter {k!r} "
                                 f"(known: {', '.join(sorted(merged))})")
            merged[k] = v
        self.params = merged
        self.triggered = False
        self.finished = False
        self.timed_out = False
        self.t_trigger: float | None = None
        self.actors: list[int] = []

    @classmethod
    def defaults(cls) -> dict[str, Any]:
        """The type's parameters with their defaults (a fresh dict): the leaderboard's, from the
        catalogue (its point parameters default to None: the behaviour derives them from the
        map), then the behaviour's own `PARAMS` (extras, and values it must approximate)."""
        from scenarios.catalog import SCENARIO_TYPES

        out: dict[str, Any] = {}
        entry = SCENARIO_TYPES.get(cls.TYPE)
        if entry is not None:
            out.update({k: v.plain() for k, v in entry.defaults.items()})
            out.update(dict.fromkeys(entry.points))
        out.update(cls.PARAMS)
        if cls.TIMEOUT:
            out.setdefault("timeout_s", FLOW_TIMEOUT_S)
        return out

    def p(self, key: str) -> Any:
        return self.params[key]

    # ---- lifecycle ---------------------------------------------------------------------------
    def setup(self, world, route: Route) -> None:
        """Project the trigger point on the route and spawn what must exist before the ego
        arrives. Call after `World.reset`."""
        self.locate(route)
        self.ego_index = 0  # the ego starts at the route's start (or parked beside it), as
        self.ego_arc = 0.0  # criteria.RouteProgress assumes
        # its own stream from the episode seed and its name: it leaves the world's draws alone
        # (so a scenario left out, or added, does not change the rest of the episode)
        self.rng = np.random.default_rng([world.seed, zlib.crc32(self.name.encode())])
        self._track_ego(world)
        self.spawn(world)

    def locate(self, route: Route) -> None:
        """Project the trigger point on `route` (nearest point facing the same way)."""
        self.route = route
        self.arc = route_arc(route)
        x, y, yaw = self.trigger_point
        d2 = np.sum((route.points - np.array([x, y])) ** 2, axis=1)
        dh = np.abs((route.heading - yaw + np.pi) % (2 * np.pi) - np.pi)
        self.trigger_index = int(np.argmin(d2 + np.where(dh > np.pi / 2, 1e6, 0.0)))
        self.trigger_arc = float(self.arc[self.trigger_index])
        self.trigger_lane = int(route.lanes[self.trigger_index])
        self.trigger_s = float(route.s[self.trigger_index])

    def tick(self, world) -> None:
        """One 20 Hz step (after `World.step`): trigger, run, end and time out."""
        self._track_ego(world)
        if self.finished:
            return
        if not self.triggered:
            near = np.hypot(*(world.ego.xy - self.route.points[self.ego_index]))
            if self.ego_arc >= self.trigger_arc - TRIGGER_M and near < TRIGGER_LATERAL_M:
                self.triggered = True
                self.t_trigger = float(world.t)
                self._quiet_junction(world)
                self.start(world)
            return
        self.update(world)
        if self.ego_arc >= self.end_arc() or self.ego_index >= len(self.route) - 2:
            self.finish(world)
        elif self.TIMEOUT and world.t - self.t_trigger > float(self.p("timeout_s")):
            self.timed_out = True
            self.finish(world)

    def _quiet_junction(self, world) -> None:
        """A junction scenario clears the next junction on the route of background traffic
        (the leaderboard's junction scenarios start with the Background Activity's
        HandleJunctionScenario; `World.quiet_junction`)."""
        from scenarios.catalog import SCENARIO_TYPES

        entry = SCENARIO_TYPES.get(self.TYPE)
        if entry is None or entry.place != "junction":
            return
        ahead = world.map.lanes.junction[self.route.lanes[self.trigger_index:]]
        hit = np.flatnonzero(ahead >= 0)
        if len(hit):
            world.quiet_junction(int(ahead[hit[0]]))

    def finish(self, world) -> None:
        """End the scenario (flows stop; actors stay until traffic upkeep or the route ends)."""
        self.finished = True

    def end_arc(self) -> float:
        """Route arc length (m) past which the scenario is over."""
        return self.trigger_arc + self.END_M

    def window(self, next_trigger_t: float | None = None) -> tuple[float, float] | None:
        """This scenario's recording window (start s, end s), None before its trigger."""
        return None if self.t_trigger is None else window(self.t_trigger, next_trigger_t)

    # ---- what the runner asks -----------------------------------------------------------------
    def to_spec(self) -> dict[str, Any]:
        """A JSON-able record that `make_scenario(**spec)` rebuilds this scenario from."""
        def plain(v: Any) -> Any:
            if isinstance(v, tuple | list | np.ndarray):
                return [plain(x) for x in v]
            return v.item() if isinstance(v, np.generic) else v

        return {"type_name": self.TYPE, "name": self.name,
                "trigger_point": [float(x) for x in self.trigger_point],
                "params": {k: plain(v) for k, v in self.params.items()}}

    @property
    def suspends_off_route(self) -> bool:
        """Whether the off-route criterion is off now (scenarios.criteria.ScenarioLike)."""
        return False

    def control_noise(self, rng: np.random.Generator) -> tuple[float, float]:
        """(d_throttle, d_steer) the runner adds to the ego's controls this step."""
        return 0.0, 0.0

    def start_pose(self, world, route: Route) -> tuple[np.ndarray, float] | None:
        """Where the ego must start ((2,) m, heading rad), when the scenario decides it."""
        return None

    # ---- hooks ------------------------------------------------------------------------------
    def spawn(self, world) -> None:
        """Actors that exist before the trigger."""

    def start(self, world) -> None:
        """What happens at the trigger."""

    def update(self, world) -> None:
        """Each step while running."""

    # ---- helpers ------------------------------------------------------------------------------
    def _track_ego(self, world) -> None:
        """The route point nearest the ego in a window from just behind the last one to 40
        points on (not over the whole route: one that loops back past its start would put an
        ego parked at the start on the loop's end and trigger every scenario on the way)."""
        pts = self.route.points
        lo = max(self.ego_index - 5, 0)
        hi = min(self.ego_index + 40, len(pts))
        d2 = np.sum((pts[lo:hi] - world.ego.xy) ** 2, axis=1)
        self.ego_index = lo + int(np.argmin(d2))
        self.ego_arc = float(self.arc[self.ego_index])

    def route_index_at(self, arc_m: float) -> int:
        """Index of the route point at arc length `arc_m` (m, clipped to the route)."""
        return int(np.clip(np.searchsorted(self.arc, arc_m), 0, len(self.arc) - 1))


__all__ = ["RECORD_S", "SCENARIOS", "Scenario", "load_types", "make_scenario",
           "recording_windows", "register", "route_arc", "window"]
