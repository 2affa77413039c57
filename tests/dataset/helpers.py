"""Shared builders for the dataset tests: CoT records and a tiny synthetic dataset folder in the
layout the generator writes (meta/info.json, meta/scenarios.parquet, meta/manifest.json,
data/<split>/shard-NNNNN.parquet)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from expert.cot import AheadDecision, CollisionActor, CoT, FinalDecision, PathClass, decide
from sim.types import LightState, RoadOption


def make_cot(**kw) -> CoT:
    """A CoT (no hazard, no ahead vehicle, far from junctions, 40 km/h in a 50 km/h zone by
    default) with `kw` replaced and the final decision and target speed set by `decide`."""
    c = CoT(light_hazard=False, light_state=LightState.NONE, stop_sign_hazard=False,
            collision_hazard=False, collision_actor=CollisionActor.NONE, collision_actor_id=-1,
            junction=False, junction_distance_m=math.inf, command=RoadOption.LANEFOLLOW,
            ahead_exists=False, ahead_decision=AheadDecision.SPEED_LIMIT,
            final_decision=FinalDecision.SPEED_LIMIT, path_class=PathClass.STRAIGHT,
            ego_speed_kmh=40.0, speed_limit_kmh=50.0, target_speed_kmh=0.0,
            ahead_distance_m=math.inf, ahead_speed_kmh=0.0, ahead_rel_speed_kmh=0.0,
            ahead_ttc_s=math.inf, waypoints=np.zeros((10, 2)), target_point=np.zeros(2))
    c = replace(c, **kw)
    final, target = decide(c)
    return replace(c, final_decision=final, target_speed_kmh=target)
