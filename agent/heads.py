"""The prediction heads of DriveCoT-Agent: which decoder query group feeds each head, how many
classes a classification head has, and the scale a regression head predicts in.

Each classification head's target is the batch field of the same name (int64 class index);
each regression head's target is the float field of the same name, clamped to `cap` and
divided by `scale` (the paper: ego speed / 30 km/h, ahead relative speed / 10 km/h), and is
supervised only where `mask` (a batch field) is true, when it names one.
"""

from __future__ import annotations

from dataclasses import dataclass

from agent.config import AgentConfig
from expert.cot import AheadDecision, CollisionActor, FinalDecision, PathClass
from sim.types import LightState


@dataclass(frozen=True)
class ClassHead:
    name: str
    group: str  # query group
    classes: int


@dataclass(frozen=True)
class RegressionHead:
    name: str
    group: str
    scale: float  # the head predicts target / scale
    cap: float = float("inf")  # targets are clamped to [-cap, cap] first
    mask: str | None = None  # batch field: supervise only where it is true


COT_CLASS_HEADS = (
    ClassHead("collision_hazard", "collision", 2),
    ClassHead("collision_actor", "collision", len(CollisionActor)),
    ClassHead("light_hazard", "light", 2),
    ClassHead("light_state", "light", len(LightState)),
    ClassHead("stop_sign_hazard", "stop_sign", 2),
    ClassHead("junction", "junction", 2),
    ClassHead("ahead_exists", "ahead", 2),
    ClassHead("ahead_decision", "ahead", len(AheadDecision)),
    ClassHead("path_class", "path", len(PathClass)),
)
COT_REGRESSION_HEADS = (
    RegressionHead("ego_speed_kmh", "path", 30.0),
    RegressionHead("ahead_rel_speed_kmh", "ahead", 10.0, mask="ahead_exists"),
    RegressionHead("ahead_distance_m", "ahead", 30.0, cap=50.0, mask="ahead_exists"),
    RegressionHead("junction_distance_m", "junction", 30.0, cap=50.0),
)
DIRECT_CLASS_HEADS = (ClassHead("final_decision", "decision", len(FinalDecision)),)

PATH_GROUP = "path"  # the query whose decoder token starts the waypoint GRU


def class_heads(cfg: AgentConfig) -> tuple[ClassHead, ...]:
    return DIRECT_CLASS_HEADS if cfg.direct_decision else COT_CLASS_HEADS


def regression_heads(cfg: AgentConfig) -> tuple[RegressionHead, ...]:
    return () if cfg.direct_decision else COT_REGRESSION_HEADS


def query_groups(cfg: AgentConfig) -> dict[str, int]:
    """Query group -> number of learnable queries, in decoder order."""
    names = [h.group for h in (*class_heads(cfg), *regression_heads(cfg))] + [PATH_GROUP]
    groups = dict.fromkeys(names, 1)
    if "collision" in groups:
        groups["collision"] = cfg.collision_queries
    return groups
