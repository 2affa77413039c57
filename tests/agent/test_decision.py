import math

import numpy as np
import torch

import agent.decision
import expert.cot
from agent.decision import final_decisions, make_cot, predicted_cots
from agent.heads import COT_CLASS_HEADS
from expert.config import ExpertConfig
from expert.cot import AheadDecision, FinalDecision
from sim.types import LightState, RoadOption


def _outputs(b: int = 1, **classes: int) -> dict[str, torch.Tensor]:
    """Network outputs whose argmax is class 0 for every head except `classes`."""
    out = {}
    for h in COT_CLASS_HEADS:
        logits = torch.zeros(b, h.classes)
        logits[:, classes.get(h.name, 0)] = 5.0
        out[h.name] = logits
    out |= {k: torch.zeros(b) for k in ("ego_speed_kmh", "ahead_rel_speed_kmh",
                                         "ahead_distance_m")}
    out["junction_distance_m"] = torch.full((b,), 50.0)
    out["waypoints"] = torch.zeros(b, 10, 2)
    return out


def _inputs(b: int = 1, command: RoadOption = RoadOption.LANEFOLLOW, ego_kmh: float = 40.0,
            junction: bool = False, junction_m: float = 50.0):
    return {"ego_speed_kmh": torch.full((b,), ego_kmh), "command": torch.full((b,), int(command)),
            "target_point": torch.tensor([[30.0, 0.0]] * b),
            "near_point": torch.tensor([[5.0, 0.0]] * b),
            "speed_limit_kmh": torch.full((b,), 50.0),
            "junction": torch.full((b,), int(junction)),
            "junction_distance_m": torch.full((b,), junction_m)}


def test_the_decision_is_the_experts_decide():
    assert agent.decision.decide is expert.cot.decide


def test_predicted_red_light_hazard_brakes():
    out = _outputs(light_hazard=1, light_state=int(LightState.RED))
    final, speed = final_decisions(out, _inputs())
    assert final.tolist() == [FinalDecision.BRAKE] and speed.tolist() == [0.0]
    cot = predicted_cots(out, _inputs())[0]
    assert cot.light_hazard and cot.light_state == LightState.RED


def test_no_hazard_drives_at_the_speed_limit_and_turns_cautiously_in_a_junction():
    final, speed = final_decisions(_outputs(), _inputs())
    assert final.tolist() == [FinalDecision.SPEED_LIMIT] and speed.tolist() == [50.0]
    final, speed = final_decisions(_outputs(), _inputs(command=RoadOption.LEFT, junction=True,
                                                       junction_m=0.0))
    assert final.tolist() == [FinalDecision.CAUTIOUS_TURN]
    assert speed.tolist() == [ExpertConfig().cautious_turn_kmh]


def test_the_junction_comes_from_the_navigation_not_the_heads():
    """The junction head and the junction-distance regression do not move the decision: the
    route's junction flag and distance do (DECISION_INPUTS)."""
    out = _outputs(junction=1)
    out["junction_distance_m"] = torch.zeros(1)
    final, _ = final_decisions(out, _inputs(command=RoadOption.LEFT))
    assert final.tolist() == [FinalDecision.SPEED_LIMIT]
    cot = predicted_cots(out, _inputs(command=RoadOption.LEFT, junction_m=5.0))[0]
    assert cot.final_decision == FinalDecision.CAUTIOUS_TURN and not cot.junction
    assert cot.junction_distance_m == 5.0


def test_the_ahead_decision_decides_even_where_the_existence_head_misses_it():
    out = _outputs(ahead_exists=1, ahead_decision=int(AheadDecision.FOLLOW_AHEAD))
    out["ahead_rel_speed_kmh"] = torch.tensor([-10.0])
    out["ahead_distance_m"] = torch.tensor([20.0])
    cot = predicted_cots(out, _inputs(ego_kmh=40.0))[0]
    assert cot.final_decision == FinalDecision.FOLLOW_AHEAD
    assert math.isclose(cot.ahead_speed_kmh, 30.0) and math.isclose(cot.ahead_ttc_s, 7.2)
    assert cot.target_speed_kmh == expert.cot.ahead_target_kmh(
        AheadDecision.FOLLOW_AHEAD, 50.0, 30.0, 20.0)
    out["ahead_exists"] = torch.tensor([[5.0, 0.0]])  # a missed existence must not hide it
    cot = predicted_cots(out, _inputs())[0]
    assert cot.ahead_exists and cot.final_decision == FinalDecision.FOLLOW_AHEAD
    out["ahead_decision"] = torch.tensor([[5.0, 0, 0, 0, 0]])  # exists, at the speed limit
    out["ahead_exists"] = torch.tensor([[0.0, 5.0]])
    cot = predicted_cots(out, _inputs())[0]
    assert cot.ahead_exists and cot.final_decision == FinalDecision.SPEED_LIMIT


def test_a_collision_hazard_brakes_and_names_the_likeliest_actor():
    out = _outputs(collision_hazard=1)  # the actor head says none: its likeliest actor
    out["collision_actor"] = torch.tensor([[5.0, 0.0, 1.0, 0.0, 0.0]])
    cot = predicted_cots(out, _inputs())[0]
    assert cot.collision_hazard and cot.collision_actor == 2
    assert cot.final_decision == FinalDecision.BRAKE
    out["collision_hazard"] = torch.tensor([[5.0, 0.0]])  # an actor without the hazard
    out["collision_actor"] = torch.tensor([[0.0, 5.0, 0.0, 0.0, 0.0]])
    cot = predicted_cots(out, _inputs())[0]
    assert not cot.collision_hazard and cot.collision_actor == 0


def test_calibrated_thresholds_move_a_binary_head():
    out = _outputs()
    out["light_hazard"] = torch.tensor([[0.0, -1.0]])
    assert not predicted_cots(out, _inputs())[0].light_hazard
    cot = predicted_cots(out, _inputs(), {"light_hazard": -1.5})[0]
    assert cot.light_hazard and cot.final_decision == FinalDecision.BRAKE


def test_direct_variant_takes_the_argmax_of_its_decision_head():
    out = {"final_decision": torch.tensor([[0.0, 0, 0, 0, 0, 3], [0, 2, 0, 0, 0, 0]]),
           "waypoints": torch.zeros(2, 10, 2)}
    final, speed = final_decisions(out, _inputs(2))
    assert final.tolist() == [FinalDecision.BRAKE, FinalDecision.FOLLOW_AHEAD]
    assert np.isnan(speed).all()


def test_make_cot_decides_from_labels():
    base = dict(light_hazard=0, light_state=0, stop_sign_hazard=1, collision_hazard=0,
                collision_actor=0, junction=0, junction_distance_m=math.inf, command=4,
                ahead_exists=0, ahead_decision=0, path_class=0, ego_speed_kmh=20.0,
                speed_limit_kmh=30.0, ahead_distance_m=math.inf, ahead_speed_kmh=0.0,
                ahead_rel_speed_kmh=0.0, ahead_ttc_s=math.inf, waypoints=np.zeros((10, 2)),
                target_point=np.array([30.0, 0.0]), near_point=np.array([5.0, 0.0]))
    assert make_cot(base).final_decision == FinalDecision.BRAKE
    assert make_cot(base | {"stop_sign_hazard": 0}).target_speed_kmh == 30.0


def test_prior_correction_undoes_the_focal_alpha_weighting():
    from agent.decision import predict_class, prior_thresholds

    logits = torch.tensor([[0.0, 1.0], [0.0, 4.0], [2.0, 0.0]])
    assert predict_class(logits).tolist() == [1, 1, 0]
    # alpha 0.95 inflated the positive odds 19 times: log 19 = 2.94 of logit undone
    thr = prior_thresholds(0.95)
    assert math.isclose(thr["collision_hazard"], math.log(19))
    assert predict_class(logits, thr["light_hazard"]).tolist() == [0, 1, 0]
    multi = torch.tensor([[0.0, 2.0, 1.0], [0.0, 4.0, 1.0]])
    assert predict_class(multi, 2.94).tolist() == [1, 1]  # multi-class heads are unweighted


def test_a_calibrated_brake_cut_of_the_ahead_decision():
    out = _outputs(ahead_exists=1)
    out["ahead_decision"] = torch.tensor([[2.0, 1.0, 0.0, 0.0, 1.5]])  # brake 0.5 short
    assert predicted_cots(out, _inputs())[0].final_decision == FinalDecision.SPEED_LIMIT
    cot = predicted_cots(out, _inputs(), {"ahead_decision.brake": -0.6})[0]
    assert cot.ahead_decision == AheadDecision.BRAKE and cot.final_decision == FinalDecision.BRAKE
    out["ahead_decision"] = torch.tensor([[1.0, 2.0, 0.0, 0.0, 3.0]])  # brake by 1.0
    cot = predicted_cots(out, _inputs(), {"ahead_decision.brake": 1.5})[0]
    assert cot.ahead_decision == AheadDecision.FOLLOW_AHEAD  # not enough: the next best
