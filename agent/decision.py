"""From the network's outputs to the final decision, through the expert's own `decide`.

The predicted classification and regression values are assembled into an `expert.cot.CoT`
record, exactly as the labels are, and `expert.cot.decide` turns it into the final decision and
target speed, so the agent and the expert cannot drift apart. What the network does not predict
comes from the agent's inputs: the measured ego speed, the navigation command, the target point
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

DECISION_INPUTS = ("ego_speed_kmh", "command", "target_point", "speed_limit_kmh")
CLASS_NAMES = frozenset(h.name for h in COT_CLASS_HEADS)


def make_cot(v: Mapping[str, Any]) -> CoT:
    """A CoT record from one sample's fields (the batch contract's names: scalars, waypoints
    (10, 2), target_point (2,)), with final_decision and target_speed_kmh from `decide`."""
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
        target_point=np.asarray(v["target_point"], np.float64))
    final, target_kmh = decide(cot)
    return replace(cot, final_decision=final, target_speed_kmh=target_kmh)


def _ttc_s(distance_m: float, rel_speed_kmh: float) -> float:
    """Time to collision (s) of a gap closing at -rel_speed; inf when not closing."""
    return distance_m / (-rel_speed_kmh / 3.6) if rel_speed_kmh < 0 else math.inf


def predict_class(logits: torch.Tensor, focal_alpha: float | None = None) -> torch.Tensor:
    """Class indices (B,) of a head's logits (B, K). With `focal_alpha` (the training's), a
    binary head's prior shift from the alpha-weighted loss is undone first: training with
    weight a_c on class c inflates its odds by a_c (the minimiser of a class-weighted loss is
    p_c a_c / sum_k p_k a_k), so argmax(logits - log a_c) picks the most probable class; the
    focal term bends this further, so it is an option (agent.losses weighs binary heads only,
    so multi-class heads are never corrected)."""
    if focal_alpha is None or logits.shape[1] != 2:
        return logits.argmax(dim=1)
    a = torch.tensor([1.0 - focal_alpha, focal_alpha], device=logits.device)
    return (logits.float() - a.log()).argmax(dim=1)


def predicted_cots(out: Mapping[str, torch.Tensor], inputs: Mapping[str, torch.Tensor],
                   focal_alpha: float | None = None) -> list[CoT]:
    """One CoT per sample of a CoT-mode model's outputs (B = batch): classes by
    `predict_class`, regressions as predicted (ahead speed = ego speed + relative speed);
    `inputs` holds DECISION_INPUTS as (B,) / (B, 2) tensors."""
    b = out["waypoints"].shape[0]
    values = {k: predict_class(t, focal_alpha) if k in CLASS_NAMES else t.float()
              for k, t in out.items()}
    values |= {k: inputs[k] for k in DECISION_INPUTS}
    rows = [{k: v[i].detach().cpu().numpy() for k, v in values.items()} for i in range(b)]
    for r in rows:
        r["ahead_speed_kmh"] = float(r["ego_speed_kmh"]) + float(r["ahead_rel_speed_kmh"])
        r["ahead_ttc_s"] = _ttc_s(float(r["ahead_distance_m"]), float(r["ahead_rel_speed_kmh"]))
    return [make_cot(r) for r in rows]


def final_decisions(out: Mapping[str, torch.Tensor], inputs: Mapping[str, torch.Tensor],
                    focal_alpha: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(final decision (B,) int64 FinalDecision, target speed (B,) km/h). The direct-decision
    variant's outputs give the argmax of its decision head and no target speed (NaN)."""
    if "final_decision" in out:
        final = predict_class(out["final_decision"], focal_alpha).cpu().numpy()
        return final, np.full(final.shape, np.nan)
    cots = predicted_cots(out, inputs, focal_alpha)
    return (np.array([int(c.final_decision) for c in cots], np.int64),
            np.array([c.target_speed_kmh for c in cots]))
