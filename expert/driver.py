"""The expert as a route-runner driver (the protocol of scenarios.runner.Driver, met
structurally: this module imports nothing from scenarios)."""

from __future__ import annotations

from expert.cot import CoT
from expert.policy import Expert
from sim.map import Map
from sim.route import Route


class ExpertDriver:
    """Wraps `expert.policy.Expert`: `reset(world_map, route)`, `step(world)` ->
    (throttle, steer, brake); the CoT of the last step in `last_cot`."""

    name = "expert"

    def __init__(self) -> None:
        self.expert: Expert | None = None
        self.last_cot: CoT | None = None

    def reset(self, world_map: Map, route: Route) -> None:
        self.expert = Expert(world_map, route)
        self.last_cot = None

    def step(self, world) -> tuple[float, float, float]:
        if self.expert is None:
            raise RuntimeError("ExpertDriver.step before reset")
        control, self.last_cot = self.expert.step(world)
        return control
