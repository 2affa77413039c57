"""The chain-of-thought (CoT) record: the contract between the expert, the dataset and the agent,
and `decide`, the one function that turns a CoT into the final decision and target speed. The
agent calls `decide` on its predicted CoT, so the two cannot drift apart.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from expert.config import ExpertConfig
from sim.types import LightState, RoadOption


class AheadDecision(IntEnum):
    SPEED_LIMIT = 0
    FOLLOW_AHEAD = 1
    SLOW_DOWN = 2
    NEAR_STATIC_APPROACH = 3
    BRAKE = 4


class FinalDecision(IntEnum):
    SPEED_LIMIT = 0
    FOLLOW_AHEAD = 1
    SLOW_DOWN = 2
    SLOW_APPROACH = 3
    CAUTIOUS_TURN = 4
    BRAKE = 5


class CollisionActor(IntEnum):
    """What the predicted collision is with: parked cars count as vehicles (as the
    leaderboard's collision criterion counts them), other static things (props, buildings,
    poles, trees) as STATIC."""

    NONE = 0
    VEHICLE = 1
    PEDESTRIAN = 2
    BICYCLE = 3
    STATIC = 4


class PathClass(IntEnum):
    STRAIGHT = 0
    TURN = 1
    LANE_CHANGE = 2


_FROM_AHEAD = {
    AheadDecision.SPEED_LIMIT: FinalDecision.SPEED_LIMIT,
    AheadDecision.FOLLOW_AHEAD: FinalDecision.FOLLOW_AHEAD,
    AheadDecision.SLOW_DOWN: FinalDecision.SLOW_DOWN,
    AheadDecision.NEAR_STATIC_APPROACH: FinalDecision.SLOW_APPROACH,
    AheadDecision.BRAKE: FinalDecision.BRAKE,
}


@dataclass(frozen=True)
class CoT:
    """One step's reasoning. Ego frame: x forward, y right (m).

    Classification: light_hazard, light_state (of the relevant light), stop_sign_hazard,
    collision_hazard, collision_actor (with collision_actor_id: an actor id, or for a static
    prop of the map `sim.collisions.static_id` of its index; NONE and -1 when none), junction
    (ego inside one), command (RoadOption: the command of the next junction on the route within
    `command_lookahead_m`, else the current one), junction_distance_m (from the ego's front to
    the next junction entry; 0 inside one, inf when none is near), ahead_exists,
    ahead_decision, final_decision, path_class.
    Numbers: speeds in km/h, distances m, ahead_ttc_s s (inf when not closing in),
    waypoints (10, 2), target_point (2,) and near_point (2,) (route points `target_point_m`
    and `near_point_m` ahead) in the ego frame.
    Perception: every other actor within range: perception_kind (P,) ActorKind, position
    (P, 2), size (P, 3) length / width / height, yaw (P,) rad relative to the ego, speed (P,) m/s.
    """

    light_hazard: bool
    light_state: LightState
    stop_sign_hazard: bool
    collision_hazard: bool
    collision_actor: CollisionActor
    collision_actor_id: int
    junction: bool
    junction_distance_m: float
    command: RoadOption
    ahead_exists: bool
    ahead_decision: AheadDecision
    final_decision: FinalDecision
    path_class: PathClass
    ego_speed_kmh: float
    speed_limit_kmh: float
    target_speed_kmh: float
    ahead_distance_m: float
    ahead_speed_kmh: float
    ahead_rel_speed_kmh: float
    ahead_ttc_s: float
    waypoints: np.ndarray
    target_point: np.ndarray
    near_point: np.ndarray
    perception_kind: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    perception_position: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    perception_size: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    perception_yaw: np.ndarray = field(default_factory=lambda: np.zeros(0))
    perception_speed: np.ndarray = field(default_factory=lambda: np.zeros(0))


DEFAULT = ExpertConfig()


def ahead_target_kmh(decision: AheadDecision, speed_limit_kmh: float, ahead_speed_kmh: float,
                     ahead_distance_m: float, cfg: ExpertConfig = DEFAULT) -> float:
    """Target speed (km/h) of each ahead decision: the limit; following: the ahead vehicle's
    speed corrected towards a gap of `follow_min_gap_m + follow_time_gap_s * speed` by
    `follow_gain_kmh_per_m` per metre of error (so following converges instead of switching
    between braking and the limit); slow down: a share of the ahead speed; the near-static
    approach speed; zero for braking. Never above the limit."""
    th = cfg.ahead
    if decision == AheadDecision.SPEED_LIMIT:
        return speed_limit_kmh
    if decision == AheadDecision.FOLLOW_AHEAD:
        v = max(ahead_speed_kmh, 0.0)
        desired = th.follow_min_gap_m + th.follow_time_gap_s * v / 3.6
        target = v + th.follow_gain_kmh_per_m * (ahead_distance_m - desired)
        return min(max(target, 0.0), speed_limit_kmh)
    if decision == AheadDecision.SLOW_DOWN:
        return min(cfg.ahead.slow_down_factor * max(ahead_speed_kmh, 0.0), speed_limit_kmh)
    if decision == AheadDecision.NEAR_STATIC_APPROACH:
        return cfg.ahead.near_static_target_kmh
    return 0.0


def cautious_approach_m(ego_speed_kmh: float, cfg: ExpertConfig = DEFAULT) -> float:
    """Distance (m) before a junction from which the ego must slow down at the comfortable
    `cautious_decel_mps2` to enter it at the cautious-turn speed (plus `cautious_margin_m`)."""
    v, vc = ego_speed_kmh / 3.6, cfg.cautious_turn_kmh / 3.6
    return max(v * v - vc * vc, 0.0) / (2 * cfg.cautious_decel_mps2) + cfg.cautious_margin_m


def decide(cot: CoT, cfg: ExpertConfig = DEFAULT) -> tuple[FinalDecision, float]:
    """(final decision, target speed km/h) from a CoT record.

    Any hazard (red light, stop sign, predicted collision) brakes. Otherwise the ahead decision
    (or the speed limit without an ahead vehicle) decides, capped at the cautious-turn speed
    when the command is a turn and the ego is inside the junction, or so close to it that it
    must start slowing now to be at that speed when it enters (`cautious_approach_m`).
    """
    if cot.light_hazard or cot.stop_sign_hazard or cot.collision_hazard:
        return FinalDecision.BRAKE, 0.0
    ahead = cot.ahead_decision if cot.ahead_exists else AheadDecision.SPEED_LIMIT
    final = _FROM_AHEAD[AheadDecision(ahead)]
    speed = ahead_target_kmh(AheadDecision(ahead), cot.speed_limit_kmh, cot.ahead_speed_kmh,
                             cot.ahead_distance_m, cfg)
    turning = cot.command in (RoadOption.LEFT, RoadOption.RIGHT)
    near = cot.junction or cot.junction_distance_m <= cautious_approach_m(cot.ego_speed_kmh, cfg)
    if near and turning and speed > cfg.cautious_turn_kmh:
        return FinalDecision.CAUTIOUS_TURN, cfg.cautious_turn_kmh
    return final, speed
