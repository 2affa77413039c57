"""Leaderboard-style agents (scenarios.agent_api) as route-runner drivers.

`load_agent_class(path)` imports an agent file as the leaderboard does (its folder put first on
sys.path, `get_entry_point()` naming the class). `AgentDriver` follows the runner's `Driver`
protocol: `reset(world_map, route)` builds a fresh agent (`cls(None, None, False)` as the
leaderboard's (host, port, debug)), hands over the global plan, calls `setup(config_path)` and
checks `sensors()` (scenarios.agent_sensors), in the leaderboard evaluator's order;
`step(world)` reads the declared sensors, calls `run_step(input_data, t)` with t the
leaderboard's timestamp (the simulated time after the tick it answers: world.t + dt) and
returns the control as (throttle, steer, brake); `destroy()` ends the agent (the evaluator
calls it after each route; `reset` does too for an agent still alive). An agent's `last_cot`
attribute, if any, is passed on to the run log.
"""

from __future__ import annotations

import importlib.util
import sys
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from scenarios.agent_api import Plan, Track, VehicleControl, gps_plan, world_plan
from scenarios.agent_sensors import AgentSensors, parse_sensors, read_sensors
from sim.map import Map
from sim.route import Route


class AgentLoadError(ValueError):
    """An agent file or class that cannot be used."""


AGENT_METHODS = ("setup", "sensors", "run_step")


def is_agent_class(obj: Any) -> bool:
    """Whether `obj` is a leaderboard-style agent class (has setup, sensors and run_step)."""
    return isinstance(obj, type) and all(callable(getattr(obj, m, None)) for m in AGENT_METHODS)


def _check_agent_class(cls: Any, where: str) -> type:
    if not is_agent_class(cls):
        missing = [m for m in AGENT_METHODS if not callable(getattr(cls, m, None))]
        why = f"lacks {', '.join(missing)}" if missing else "not a class"
        raise AgentLoadError(f"{where}: {cls!r} is not an agent class ({why}; an agent class "
                             f"has {', '.join(AGENT_METHODS)})")
    return cls


def load_agent_class(path: Path | str) -> type:
    """The agent class of a leaderboard-style agent file (the one `get_entry_point()` names)."""
    path = Path(path).resolve()
    if not path.is_file():
        raise AgentLoadError(f"agent file {path} does not exist")
    name = f"drivecot_agent_{path.stem}_{zlib.crc32(str(path).encode()):08x}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise AgentLoadError(f"agent file {path}: not an importable Python file")
    if str(path.parent) not in sys.path:
        sys.path.insert(0, str(path.parent))  # as the leaderboard does: sibling imports work
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    entry = getattr(module, "get_entry_point", None)
    if not callable(entry):
        raise AgentLoadError(f"agent file {path}: no get_entry_point() function (it must return "
                             "the name of the agent class)")
    cls_name = entry()
    cls = getattr(module, str(cls_name), None)
    if cls is None:
        raise AgentLoadError(f"agent file {path}: get_entry_point() returned {cls_name!r}, "
                             "which names nothing in the file")
    return _check_agent_class(cls, f"agent file {path}")


class AgentDriver:
    """A leaderboard-style agent class as a route-runner driver (module docstring)."""

    def __init__(self, agent_class: type, config_path: str = "", name: str | None = None,
                 track: Track = Track.SENSORS) -> None:
        if track in (Track.MAP, Track.MAP_QUALIFIER):
            raise AgentLoadError(f"track {track.value}: the MAP tracks need sensor."
                                 f"opendrive_map, which this simulator cannot give yet; use "
                                 f"SENSORS or SENSORS_QUALIFIER")
        self.agent_class = _check_agent_class(agent_class, "AgentDriver")
        self.config_path = str(config_path or "")
        self.name = name or agent_class.__name__
        self.track = track  # the track evaluated (the leaderboard's --track)
        self.agent: Any = None
        self.sensors = AgentSensors()
        self.rng: np.random.Generator | None = None
        self.noise: np.random.Generator | None = None

    @classmethod
    def from_file(cls, path: Path | str, config_path: str = "",
                  track: Track = Track.SENSORS) -> AgentDriver:
        return cls(load_agent_class(path), config_path, f"file:{path}", track)

    @property
    def last_cot(self) -> Any:
        return getattr(self.agent, "last_cot", None)

    def _start(self, plan: Plan) -> None:
        """A fresh agent as the leaderboard's evaluator makes one: built, given its plan, set
        up, its sensors read."""
        self.destroy()
        self.agent = self.agent_class(None, None, False)
        self.agent.set_global_plan(gps_plan(plan), plan)
        self.agent.setup(self.config_path)
        if getattr(self.agent, "track", Track.SENSORS) != self.track:
            raise AgentLoadError(f"{self.name}: the agent's track is {self.agent.track}, the "
                                 f"evaluation's {self.track} (--track)")
        self.sensors = parse_sensors(self.agent.sensors(),
                                     qualifier=self.track == Track.SENSORS_QUALIFIER)

    def check(self) -> None:
        """Build and set up an agent (an empty plan) and check its sensors (SensorSpecError),
        then destroy it."""
        self._start([])
        self.destroy()

    def reset(self, world_map: Map, route: Route) -> None:
        self._start(world_plan(route.points, route.heading, route.options))
        self.rng = None

    def step(self, world) -> tuple[float, float, float]:
        if self.agent is None:
            raise RuntimeError("AgentDriver.step before reset")
        if self.rng is None:  # the cameras' and the noise's own streams, from the episode seed
            self.rng = np.random.default_rng([int(world.seed), 0xCA3])
            self.noise = np.random.default_rng([int(world.seed), 0x6E5])
        control = self.agent.run_step(read_sensors(world, self.sensors, self.rng, self.noise),
                                      float(world.t + world.dt))  # the LB's: after the tick
        try:
            return VehicleControl(control.throttle, control.steer, control.brake,
                                  bool(getattr(control, "hand_brake", False))).as_tuple()
        except (AttributeError, TypeError, ValueError):
            raise TypeError(f"{self.name}: run_step returned {control!r}; it must return a "
                            "VehicleControl (throttle, steer, brake, hand_brake)") from None

    def destroy(self) -> None:
        if self.agent is not None:
            destroy = getattr(self.agent, "destroy", None)
            if callable(destroy):
                destroy()
            self.agent = None


__all__ = ["AgentDriver", "AgentLoadError", "is_agent_class", "load_agent_class"]
