"""From the network's outputs to the final decision, through the expert's own `decide`.

The predicted classification and regression values are assembled into an `expert.cot.CoT`
record, exactly as the labels are, and `expert.cot.decide` turns it into the final decision and
target speed, so the agent and the expert cannot drift apart. What the network does not predict
comes from the agent's inputs: the measured ego speed, the navigation command, the route points
and the speed limit of the current road (known to a driver from the map).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np
import torch

from agent.heads import COT_CLASS_HEADS
from expert.cot import (
    AheadDecision,
    CollisionActor,
    CoT,
    FinalDecision,
    PathClass,
    decide,
)
from sim.types import LightState, RoadOption

DECISION_INPUTS = ("ego_speed_kmh", "command", "target_point", "near_point", "speed_limit_kmh",
                   "junction", "junction_distance_m")
"""What the decision takes from the navigation (expert.navigation, as the expert labels it)
rather than from the model's heads: the ego's speed and its lane's limit, the route's command
and points, whether the ego is inside a junction and how far the next one is. The junction
head and the junction-distance regression are then auxiliary targets only."""
CLASS_NAMES = frozenset(h.name for h in COT_CLASS_HEADS)
BINARY_NAMES = tuple(h.name for h in COT_CLASS_HEADS if h.classes == 2)
CLASS_CUTS = {"ahead_decision.brake": ("ahead_decision", int(AheadDecision.BRAKE))}
"""Calibrated classes of multi-class heads ("head.class" -> (head, class index)): the class
is predicted where its logit exceeds the largest other logit by the threshold, else the
argmax of the others."""


def margin(logits: torch.Tensor, c: int) -> torch.Tensor:
    """(B,) logit of class `c` minus the largest other logit (for a binary head with c = 1:
    logit_1 - logit_0)."""
    others = torch.cat([logits[:, :c], logits[:, c + 1:]], dim=1)
    return (logits[:, c] - others.max(dim=1).values).float()


def make_cot(v: Mapping[str, Any]) -> CoT:
    """A CoT record from one sample's fields (the batch contract's names: scalars, waypoints
    (10, 2), target_point and near_point (2,)), with final_decision and target_speed_kmh
    from `decide`."""
    cot = CoT(
        light_hazard=bool(v["light_hazard"]), light_state=LightState(int(v["light_state"])),
        stop_sign_hazard=bool(v["stop_sign_hazard"]),
        collision_hazard=bool(v["collision_hazard"]),
        collision_actor=CollisionActor(int(v["collision_actor"])), collision_actor_id=-1,
        junction=bool(v["junction"]), junction_distance_m=float(v["junction_distance_m"]),
        command=RoadOption(int(v["command"])), ahead_exists=bool(v["ahead_exists"]),
        ahead_decision=AheadDecision(int(v["ahead_decision"])),
        final_decision=FinalDecision.SPEED_LIMIT, path_class=PathClass(int(v["path_class"])),
        ego_speed_kmh=float(v["ego_speed_kmh"]), speed_limit_kmh=float(v["speed_limit_kmh"]),
        target_speed_kmh=0.0, ahead_distance_m=float(v["ahead_distance_m"]),
        ahead_speed_kmh=float(v["ahead_speed_kmh"]),
        ahead_rel_speed_kmh=float(v["ahead_rel_speed_kmh"]), ahead_ttc_s=float(v["ahead_ttc_s"]),
        waypoints=np.asarray(v["waypoints"], np.float64),
        target_point=np.asarray(v["target_point"], np.float64),
        near_point=np.asarray(v["near_point"], np.float64))
    final, target_kmh = decide(cot)
    return replace(cot, final_decision=final, target_speed_kmh=target_kmh)


def _ttc_s(distance_m: float, rel_speed_kmh: float) -> float:
    """Time to collision (s) of a gap closing at -rel_speed; inf when not closing."""
    return distance_m / (-rel_speed_kmh / 3.6) if rel_speed_kmh < 0 else math.inf


def prior_thresholds(focal_alpha: float) -> dict[str, float]:
    """Thresholds that undo a binary head's prior shift from the alpha-weighted focal loss:
    training with weight a_c on class c inflates its odds by a_c (the minimiser of a
    class-weighted loss is p_c a_c / sum_k p_k a_k), so logit_1 - logit_0 > ln(a / (1 - a))
    picks the more probable class; the focal term bends this further, so it is an option
    (agent.losses weighs binary heads only, so multi-class heads are never corrected)."""
    return dict.fromkeys(BINARY_NAMES, math.log(focal_alpha / (1.0 - focal_alpha)))


def predict_class(logits: torch.Tensor, threshold: float | None = None) -> torch.Tensor:
    """Class indices (B,) of a head's logits (B, K): the argmax; for a binary head with a
    `threshold`, 1 where logit_1 - logit_0 > threshold (0 is the argmax)."""
    if threshold is None or logits.shape[1] != 2:
        return logits.argmax(dim=1)
    return ((logits[:, 1] - logits[:, 0]).float() > threshold).long()


def predicted_classes(out: Mapping[str, torch.Tensor],
                      thresholds: Mapping[str, float] | None = None) -> dict[str, torch.Tensor]:
    """Every class head's predicted class (B,) (binary heads and the CLASS_CUTS classes by
    their thresholds, the rest by argmax) with the decision rules the CoT needs:
    - the collision hazard head alone decides a hazard (its threshold), and the actor of a
      hazard is the actor head's likeliest actor class (its argmax over the classes but none),
      so a hazard "with no actor" cannot happen (the actor head, trained on ~4 % positives,
      names an actor far less often than the hazard fires);
    - an ahead vehicle exists where its head says so or the ahead decision is not the speed
      limit (the decision is what `decide` uses; a missed existence must not hide a brake)."""
    thr = thresholds or {}
    cls = {k: predict_class(t, thr.get(k)) for k, t in out.items() if k in CLASS_NAMES}
    for key, (head, c) in CLASS_CUTS.items():
        if key in thr and head in out:
            rest = out[head].clone()
            rest[:, c] = -torch.inf
            cls[head] = torch.where(margin(out[head], c) > thr[key], c, rest.argmax(dim=1))
    if "collision_hazard" in cls:
        actor = out["collision_actor"][:, 1:].argmax(dim=1) + 1
        cls["collision_actor"] = torch.where(cls["collision_hazard"].bool(), actor, 0)
    if "ahead_exists" in cls:
        ahead = cls["ahead_decision"] != int(AheadDecision.SPEED_LIMIT)
        cls["ahead_exists"] = (cls["ahead_exists"].bool() | ahead).long()
    return cls


def predicted_cots(out: Mapping[str, torch.Tensor], inputs: Mapping[str, torch.Tensor],
                   thresholds: Mapping[str, float] | None = None) -> list[CoT]:
    """One CoT per sample of a CoT-mode model's outputs (B = batch): classes by
    `predicted_classes`, regressions as predicted (ahead speed = ego speed + relative speed),
    DECISION_INPUTS from `inputs` ((B,) / (B, 2) tensors)."""
    b = out["waypoints"].shape[0]
    values = {k: t.float() for k, t in out.items() if k not in CLASS_NAMES}
    values |= predicted_classes(out, thresholds)
    values |= {k: inputs[k] for k in DECISION_INPUTS}
    rows = [{k: v[i].detach().cpu().numpy() for k, v in values.items()} for i in range(b)]
    for r in rows:
        r["ahead_speed_kmh"] = float(r["ego_speed_kmh"]) + float(r["ahead_rel_speed_kmh"])
        r["ahead_ttc_s"] = _ttc_s(float(r["ahead_distance_m"]), float(r["ahead_rel_speed_kmh"]))
    return [make_cot(r) for r in rows]


def final_decisions(out: Mapping[str, torch.Tensor], inputs: Mapping[str, torch.Tensor],
                    thresholds: Mapping[str, float] | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(final decision (B,) int64 FinalDecision, target speed (B,) km/h). The direct-decision
    variant's outputs give the argmax of its decision head and no target speed (NaN)."""
    if "final_decision" in out:
        final = out["final_decision"].argmax(dim=1).cpu().numpy()
        return final, np.full(final.shape, np.nan)
    cots = predicted_cots(out, inputs, thresholds)
    return (np.array([int(c.final_decision) for c in cots], np.int64),
            np.array([c.target_speed_kmh for c in cots]))
