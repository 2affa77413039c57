"""decide(): hazards brake, the ahead decision maps to its final decision, cautious turns."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from expert.config import ExpertConfig
from expert.cot import (
    AheadDecision,
    CollisionActor,
    CoT,
    FinalDecision,
    PathClass,
    ahead_target_kmh,
    decide,
)
from sim.types import LightState, RoadOption

LIMIT = 50.0


def base_cot(**kw) -> CoT:
    """A CoT with no hazard, no ahead vehicle, outside junctions, following the lane."""
    c = CoT(light_hazard=False, light_state=LightState.NONE, stop_sign_hazard=False,
            collision_hazard=False, collision_actor=CollisionActor.NONE, collision_actor_id=-1,
            junction=False, junction_distance_m=math.inf, command=RoadOption.LANEFOLLOW,
            ahead_exists=False,
            ahead_decision=AheadDecision.SPEED_LIMIT, final_decision=FinalDecision.SPEED_LIMIT,
            path_class=PathClass.STRAIGHT, ego_speed_kmh=40.0, speed_limit_kmh=LIMIT,
            target_speed_kmh=0.0, ahead_distance_m=math.inf, ahead_speed_kmh=0.0,
            ahead_rel_speed_kmh=0.0, ahead_ttc_s=math.inf, waypoints=np.zeros((10, 2)),
            target_point=np.zeros(2), near_point=np.zeros(2))
    return replace(c, **kw)


AHEAD = dict(ahead_exists=True, ahead_distance_m=20.0, ahead_speed_kmh=30.0,
             ahead_rel_speed_kmh=-10.0, ahead_ttc_s=7.2)


def test_no_ahead_drives_at_the_limit() -> None:
    assert decide(base_cot()) == (FinalDecision.SPEED_LIMIT, LIMIT)
    # a stale ahead decision without an ahead vehicle is ignored
    assert decide(base_cot(ahead_decision=AheadDecision.BRAKE)) == (FinalDecision.SPEED_LIMIT,
                                                                     LIMIT)


@pytest.mark.parametrize("hazard", [
    dict(light_hazard=True, light_state=LightState.RED),
    dict(stop_sign_hazard=True),
    dict(collision_hazard=True, collision_actor=CollisionActor.PEDESTRIAN, collision_actor_id=3),
    dict(collision_hazard=True, collision_actor=CollisionActor.VEHICLE, collision_actor_id=4),
])
@pytest.mark.parametrize("extra", [{}, AHEAD, dict(junction=True, command=RoadOption.LEFT)])
def test_any_hazard_brakes(hazard: dict, extra: dict) -> None:
    assert decide(base_cot(**hazard, **extra)) == (FinalDecision.BRAKE, 0.0)


@pytest.mark.parametrize(("ahead", "final"), [
    (AheadDecision.SPEED_LIMIT, FinalDecision.SPEED_LIMIT),
    (AheadDecision.FOLLOW_AHEAD, FinalDecision.FOLLOW_AHEAD),
    (AheadDecision.SLOW_DOWN, FinalDecision.SLOW_DOWN),
    (AheadDecision.NEAR_STATIC_APPROACH, FinalDecision.SLOW_APPROACH),
    (AheadDecision.BRAKE, FinalDecision.BRAKE),
])
def test_ahead_decision_maps_to_final(ahead: AheadDecision, final: FinalDecision) -> None:
    cot = base_cot(**AHEAD, ahead_decision=ahead)
    got, speed = decide(cot)
    assert got == final
    assert speed == pytest.approx(ahead_target_kmh(ahead, LIMIT, 30.0, 20.0))
    assert 0.0 <= speed <= LIMIT


def test_ahead_target_speeds() -> None:
    """Limit, 0 for braking, 10 km/h near-static approach, slow down below the ahead speed."""
    cfg = ExpertConfig()
    assert ahead_target_kmh(AheadDecision.SPEED_LIMIT, LIMIT, 30.0, 20.0) == LIMIT
    assert ahead_target_kmh(AheadDecision.BRAKE, LIMIT, 30.0, 20.0) == 0.0
    assert ahead_target_kmh(AheadDecision.NEAR_STATIC_APPROACH, LIMIT, 1.0, 8.0) == 10.0
    assert ahead_target_kmh(AheadDecision.SLOW_DOWN, LIMIT, 30.0, 20.0) == pytest.approx(
        cfg.ahead.slow_down_factor * 30.0)
    assert ahead_target_kmh(AheadDecision.SLOW_DOWN, LIMIT, 30.0, 20.0) < 30.0
    # following closes a large gap faster than the ahead vehicle, opens a small one slower
    far = ahead_target_kmh(AheadDecision.FOLLOW_AHEAD, LIMIT, 30.0, 40.0)
    near = ahead_target_kmh(AheadDecision.FOLLOW_AHEAD, LIMIT, 30.0, 5.0)
    assert near < 30.0 < far <= LIMIT


def test_near_static_is_slow_approach_at_10() -> None:
    cot = base_cot(**dict(AHEAD, ahead_speed_kmh=1.0, ahead_distance_m=8.0),
                   ahead_decision=AheadDecision.NEAR_STATIC_APPROACH)
    assert decide(cot) == (FinalDecision.SLOW_APPROACH, 10.0)


@pytest.mark.parametrize("command", [RoadOption.LEFT, RoadOption.RIGHT])
def test_cautious_turn_in_junction(command: RoadOption) -> None:
    assert decide(base_cot(junction=True, command=command)) == (FinalDecision.CAUTIOUS_TURN,
                                                                30.0)
    # an ahead decision faster than 30 km/h is capped too
    cot = base_cot(**AHEAD, junction=True, command=command,
                   ahead_decision=AheadDecision.FOLLOW_AHEAD)
    assert decide(cot) == (FinalDecision.CAUTIOUS_TURN, 30.0)
    # a slower decision stays
    cot = base_cot(**AHEAD, junction=True, command=command, ahead_decision=AheadDecision.BRAKE)
    assert decide(cot) == (FinalDecision.BRAKE, 0.0)


@pytest.mark.parametrize(("junction", "command"), [
    (False, RoadOption.LEFT), (True, RoadOption.STRAIGHT), (True, RoadOption.LANEFOLLOW)])
def test_no_cautious_turn_otherwise(junction: bool, command: RoadOption) -> None:
    assert decide(base_cot(junction=junction, command=command)) == (FinalDecision.SPEED_LIMIT,
                                                                    LIMIT)


def test_cautious_turn_keeps_limit_below_30() -> None:
    assert decide(base_cot(junction=True, command=RoadOption.LEFT, speed_limit_kmh=20.0)) == (
        FinalDecision.SPEED_LIMIT, 20.0)


def test_cautious_turn_starts_on_the_approach() -> None:
    """Before a turn the cap starts where slowing comfortably reaches 30 km/h at the entry."""
    from expert.cot import cautious_approach_m

    near = cautious_approach_m(50.0) - 0.5
    cot = base_cot(ego_speed_kmh=50.0, junction_distance_m=near, command=RoadOption.RIGHT)
    assert decide(cot) == (FinalDecision.CAUTIOUS_TURN, 30.0)
    far = base_cot(ego_speed_kmh=50.0, junction_distance_m=near + 5.0, command=RoadOption.RIGHT)
    assert decide(far) == (FinalDecision.SPEED_LIMIT, LIMIT)
    straight = base_cot(ego_speed_kmh=50.0, junction_distance_m=near, command=RoadOption.STRAIGHT)
    assert decide(straight) == (FinalDecision.SPEED_LIMIT, LIMIT)
