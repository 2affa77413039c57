"""A CoT-corruption driver: the expert's own CoT with false positives and false negatives
injected per head, through the agent's decision layer (agent.driver.CoTDriver: `decide`, the
stop-sign state, the creep net, waypoints, the expert's PIDs) at the agent's 4 Hz.

It measures what errors of the learned heads cost closed loop, without a model:

    drivecot-eval --agent agent.corrupt:CorruptedExpertDriver --agent-config C.json

C.json: {"fp": {"collision_hazard": 0.1}, "fn": {"light_hazard": 0.05}, "when": "rest",
"seed": 0, "driver": {DriverConfig fields}}. Heads (`HEADS`): light_hazard, stop_sign_hazard,
collision_hazard (a false one names a vehicle) and ahead_brake (a false positive: a vehicle
3 m ahead to brake for; a false negative: the ahead vehicle missed). Each inference draws each
head's error independently with its rate, only where `when` holds ("always", "rest": the ego
below 0.1 m/s, "moving"): random or state-dependent errors.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from agent.driver import CoTDriver, DriverConfig
from expert.cot import AheadDecision, CollisionActor, CoT, decide
from expert.navigation import Navigation
from expert.policy import Expert
from sim.fields import from_mapping, read_json_object
from sim.map import Map
from sim.route import Route

HEADS = ("light_hazard", "stop_sign_hazard", "collision_hazard", "ahead_brake")
WHEN = ("always", "rest", "moving")
REST_MPS = 0.1
FALSE_AHEAD_M = 3.0


@dataclass(frozen=True)
class Corruption:
    """fp / fn: head -> probability per inference of a false positive (where the expert says
    no) / a false negative (where it says yes); when: the state in which errors are drawn;
    seed: the draws."""

    fp: dict[str, float] = field(default_factory=dict)
    fn: dict[str, float] = field(default_factory=dict)
    when: str = "always"
    seed: int = 0

    def __post_init__(self) -> None:
        for kind in ("fp", "fn"):
            for head, rate in getattr(self, kind).items():
                if head not in HEADS:
                    raise ValueError(f"Corruption: {kind} head {head!r} is not one of {HEADS}")
                if not 0.0 <= rate <= 1.0:
                    raise ValueError(f"Corruption: {kind}[{head!r}] = {rate!r} must be in [0, 1]")
        if self.when not in WHEN:
            raise ValueError(f"Corruption: when {self.when!r} must be one of {WHEN}")


def _truth(cot: CoT, head: str) -> bool:
    if head == "ahead_brake":
        return bool(cot.ahead_exists)
    return bool(getattr(cot, head))


def _set(cot: CoT, head: str, value: bool) -> CoT:
    if head == "ahead_brake":
        if value:
            return replace(cot, ahead_exists=True, ahead_decision=AheadDecision.BRAKE,
                           ahead_distance_m=FALSE_AHEAD_M, ahead_speed_kmh=0.0)
        return replace(cot, ahead_exists=False, ahead_decision=AheadDecision.SPEED_LIMIT)
    if head == "collision_hazard":
        return replace(cot, collision_hazard=value, collision_actor=CollisionActor.VEHICLE
                       if value else CollisionActor.NONE)
    return replace(cot, **{head: value})


def corrupt(cot: CoT, c: Corruption, rng: np.random.Generator, speed_mps: float) -> CoT:
    """The CoT with each head's error drawn (`Corruption`), re-decided."""
    active = c.when == "always" or (c.when == "rest") == (speed_mps < REST_MPS)
    draws = rng.random(len(HEADS))  # drawn every inference: the stream does not depend on state
    if not active:
        return cot
    out = cot
    for head, u in zip(HEADS, draws, strict=True):
        truth = _truth(cot, head)
        rate = (c.fn if truth else c.fp).get(head, 0.0)
        if u < rate:
            out = _set(out, head, not truth)
    if out is cot:
        return cot
    final, target = decide(out)
    return replace(out, final_decision=final, target_speed_kmh=target)


class CorruptedExpertDriver(CoTDriver):
    """The expert (stepping every tick, its state kept) whose CoT, corrupted at every
    inference, drives through the agent's decision layer (module docstring)."""

    name = "corrupted-expert"

    def __init__(self, corruption: Corruption | None = None, config: DriverConfig | None = None):
        super().__init__(config)
        self.corruption = corruption or Corruption()

    @classmethod
    def from_config(cls, path: str) -> CorruptedExpertDriver:
        """From a JSON file (module docstring); unknown keys raise naming the file."""
        d = read_json_object(path)
        driver = from_mapping(DriverConfig, d.pop("driver", {}), where=f"{path}: driver")
        return cls(from_mapping(Corruption, d, where=path), driver)

    def reset(self, world_map: Map, route: Route) -> None:
        super().reset(world_map, route)
        self.expert = Expert(world_map, route)
        self.rng = np.random.default_rng(self.corruption.seed)

    def step(self, world) -> tuple[float, float, float]:
        _, self.expert_cot = self.expert.step(world)
        return super().step(world)

    def _infer(self, world, kmh: float, nav: Navigation) -> None:
        e = world.ego
        cot = corrupt(self.expert_cot, self.corruption, self.rng, e.speed)
        cot = self._stop_sign_state(cot, e)
        self.last_cot, self.target_kmh = cot, cot.target_speed_kmh
        self._plan(e, cot.waypoints)


__all__ = ["HEADS", "CorruptedExpertDriver", "Corruption", "corrupt"]
