"""Text annotations of a CoT record: one sentence per aspect (light, stop sign, collision,
junction, ahead vehicle) and one for the final decision and its reason, each drawn from several
phrasings by a seeded generator, with the CoT's numbers filled in.

Numbers: speeds in whole km/h, distances in m (one decimal below 10 m, whole metres above),
times in s (one decimal); an infinite distance or time is phrased without a number.
The decision's reason follows `expert.cot.decide`: any hazard (light, stop sign, collision)
brakes; otherwise a cautious turn caps the speed; otherwise the ahead vehicle (or the free road)
decides.
"""

from __future__ import annotations

import math

import numpy as np

from expert.config import ExpertConfig
from expert.cot import DEFAULT, AheadDecision, CollisionActor, CoT, FinalDecision, PathClass
from expert.formulas import collision_horizon_frames, safety_distance_m
from sim.types import LightState, RoadOption

_ACTOR = {CollisionActor.NONE: "road user", CollisionActor.VEHICLE: "vehicle",
          CollisionActor.PEDESTRIAN: "pedestrian", CollisionActor.BICYCLE: "cyclist",
          CollisionActor.STATIC: "obstacle"}
_COMMAND = {RoadOption.VOID: "follow the route", RoadOption.LEFT: "turn left",
            RoadOption.RIGHT: "turn right", RoadOption.STRAIGHT: "go straight",
            RoadOption.LANEFOLLOW: "follow the lane",
            RoadOption.CHANGELANELEFT: "change to the left lane",
            RoadOption.CHANGELANERIGHT: "change to the right lane"}
_AHEAD_ACT = {AheadDecision.SPEED_LIMIT: "keep to the speed limit",
              AheadDecision.FOLLOW_AHEAD: "follow it",
              AheadDecision.SLOW_DOWN: "slow down",
              AheadDecision.NEAR_STATIC_APPROACH: "approach it slowly",
              AheadDecision.BRAKE: "brake"}
_AHEAD_REASON = {AheadDecision.SPEED_LIMIT: "the vehicle ahead is {d} away, far enough",
                 AheadDecision.FOLLOW_AHEAD: "a vehicle drives {d} ahead at {v} km/h",
                 AheadDecision.SLOW_DOWN: "the vehicle ahead, {d} away, is closing in",
                 AheadDecision.NEAR_STATIC_APPROACH: "the vehicle ahead is nearly stopped {d} away",
                 AheadDecision.BRAKE: "the vehicle ahead is too close, only {d} away"}
_FINAL_ACT = {FinalDecision.SPEED_LIMIT: "drive at the speed limit of {limit} km/h",
              FinalDecision.FOLLOW_AHEAD: "follow the vehicle ahead at {target} km/h",
              FinalDecision.SLOW_DOWN: "slow down to {target} km/h",
              FinalDecision.SLOW_APPROACH: "approach slowly at {target} km/h",
              FinalDecision.CAUTIOUS_TURN: "slow to {target} km/h for the turn",
              FinalDecision.BRAKE: "brake to a stop"}

_LIGHT_NONE = ("No traffic light affects the route here.",
               "There is no traffic light ahead.",
               "No traffic light is relevant to the ego.")
_LIGHT_HAZARD = ("The light ahead is {state} and within the {safety} safety distance: stop.",
                 "A {state} light lies inside the {safety} safety box, so the ego must stop.",
                 "{State} light within {safety} ahead: stop before the line.")
_LIGHT_LATER = ("The light ahead is {state}, but not yet within the {safety} safety distance.",
                "A {state} light is ahead, beyond the {safety} safety box for now.",
                "{State} light ahead, still outside the {safety} safety distance.")
_LIGHT_GREEN = ("The light ahead is green: go on.",
                "A green light is ahead, so the ego may pass.",
                "Green light ahead: no need to stop.")
_SIGN_HAZARD = ("A stop sign is within the {safety} safety distance: stop before it.",
                "The ego must stop at the stop sign inside the {safety} safety box.",
                "Stop sign within {safety} ahead: come to a full stop.")
_SIGN_NONE = ("No stop sign requires a stop.",
              "There is no stop sign to stop at.",
              "No stop sign ahead needs attention.")
_COLLISION_HAZARD = ("A {actor} is predicted to collide with the ego within {horizon} s: brake.",
                     "The {horizon} s forecast hits a {actor}, so the ego must brake.",
                     "Collision risk with a {actor} in the next {horizon} s: brake.")
_COLLISION_NONE = ("No collision is predicted in the next {horizon} s.",
                   "The {horizon} s forecast shows no collision.",
                   "Nothing is predicted to hit the ego within {horizon} s.")
_JUNCTION_INSIDE = ("The ego is inside a junction and will {cmd}.",
                    "Inside the junction now; the command is to {cmd}.",
                    "The ego drives through a junction, where it has to {cmd}.")
_JUNCTION_NEAR = ("The next junction is {d} ahead, where the ego will {cmd}.",
                  "A junction comes in {d}; there the command is to {cmd}.",
                  "In {d} the ego reaches a junction and has to {cmd}.")
_JUNCTION_FAR = ("No junction is near; the command is to {cmd}.",
                 "There is no junction close ahead, so the ego will {cmd}.",
                 "No junction within reach: {cmd}.")
_AHEAD_NONE = ("No vehicle is ahead in the ego lane.",
               "The lane ahead is free of vehicles.",
               "There is no vehicle in front of the ego.")
_AHEAD = ("A vehicle is {d} ahead at {v} km/h, {motion}: {act}.",
          "The vehicle ahead drives at {v} km/h, {d} away and {motion}, so {act}.",
          "Vehicle in front: {d} away, {v} km/h, {motion}; {act}.")
_DECISION = ("Decision: {act}, because {reason}.",
             "{Act} since {reason}.",
             "As {reason}, {act}.")


def metres(d: float) -> str:
    """'8.4 m' below 10 m, '23 m' above."""
    return f"{d:.1f} m" if d < 10.0 else f"{round(d):d} m"


def kmh(v: float) -> str:
    """A speed (km/h) as a whole number, without a negative zero."""
    return str(round(v) + 0)


def _capital(s: str) -> str:
    return s[:1].upper() + s[1:]


def _pick(rng: np.random.Generator, phrasings: tuple[str, ...], **fields: str) -> str:
    """One of the phrasings, filled in; `{Name}` fields get the value capitalised."""
    caps = {_capital(k): _capital(v) for k, v in fields.items()}
    return phrasings[int(rng.integers(len(phrasings)))].format(**fields, **caps)


def _light(cot: CoT, rng: np.random.Generator, safety: str) -> str:
    state = LightState(cot.light_state)
    if state == LightState.NONE and not cot.light_hazard:
        return _pick(rng, _LIGHT_NONE)
    if state == LightState.GREEN and not cot.light_hazard:
        return _pick(rng, _LIGHT_GREEN)
    name = state.name.lower() if state != LightState.NONE else "signalled"
    return _pick(rng, _LIGHT_HAZARD if cot.light_hazard else _LIGHT_LATER, state=name,
                 safety=safety)


def _collision(cot: CoT, rng: np.random.Generator, cfg: ExpertConfig) -> str:
    horizon = f"{collision_horizon_frames(cot.ego_speed_kmh, cfg) / cfg.fps:.0f}"
    if cot.collision_hazard:
        return _pick(rng, _COLLISION_HAZARD, horizon=horizon,
                     actor=_ACTOR[CollisionActor(cot.collision_actor)])
    return _pick(rng, _COLLISION_NONE, horizon=horizon)


LANE_SIDE_M = 0.1  # the last waypoint this far (m) to one side names the lane change's side


def command_words(cot: CoT) -> str:
    """What the ego will do next, as the junction sentence says it: the command's words, but
    a lane change that the planned path makes under a lane-follow (or no) command is named as
    one, on the side of the last waypoint (ego frame, y right; "change lanes" where it lies
    within LANE_SIDE_M of straight ahead)."""
    cmd = RoadOption(cot.command)
    if (PathClass(cot.path_class) == PathClass.LANE_CHANGE
            and cmd in (RoadOption.LANEFOLLOW, RoadOption.VOID)):
        y = float(np.asarray(cot.waypoints)[-1, 1])
        if abs(y) < LANE_SIDE_M:
            return "change lanes"
        return _COMMAND[RoadOption.CHANGELANELEFT if y < 0 else RoadOption.CHANGELANERIGHT]
    return _COMMAND[cmd]


def _junction(cot: CoT, rng: np.random.Generator) -> str:
    cmd = command_words(cot)
    if cot.junction:
        return _pick(rng, _JUNCTION_INSIDE, cmd=cmd)
    if math.isfinite(cot.junction_distance_m):
        return _pick(rng, _JUNCTION_NEAR, cmd=cmd, d=metres(cot.junction_distance_m))
    return _pick(rng, _JUNCTION_FAR, cmd=cmd)


def _gap(cot: CoT) -> str:
    return metres(cot.ahead_distance_m) if math.isfinite(cot.ahead_distance_m) else "some way"


def _ahead(cot: CoT, rng: np.random.Generator) -> str:
    if not cot.ahead_exists:
        return _pick(rng, _AHEAD_NONE)
    if math.isfinite(cot.ahead_ttc_s):
        motion = (f"closing in at {kmh(-cot.ahead_rel_speed_kmh)} km/h with "
                  f"{cot.ahead_ttc_s:.1f} s to collision")
    else:
        motion = "not closing in"
    return _pick(rng, _AHEAD, d=_gap(cot), v=kmh(cot.ahead_speed_kmh), motion=motion,
                 act=_AHEAD_ACT[AheadDecision(cot.ahead_decision)])


def reason(cot: CoT) -> str:
    """Why the CoT's final decision holds, in `expert.cot.decide`'s order: the hazards (all of
    them), else the cautious turn, else the ahead vehicle, else the free road."""
    hazards = []
    if cot.light_hazard:
        state = LightState(cot.light_state)
        hazards.append(f"the light ahead is {state.name.lower()}" if state != LightState.NONE
                       else "the light ahead says stop")
    if cot.stop_sign_hazard:
        hazards.append("a stop sign is within the safety distance")
    if cot.collision_hazard:
        hazards.append(f"a collision with a {_ACTOR[CollisionActor(cot.collision_actor)]} "
                       "is predicted")
    if hazards:
        return " and ".join(hazards)
    if FinalDecision(cot.final_decision) == FinalDecision.CAUTIOUS_TURN:
        return f"the ego has to {_COMMAND[RoadOption(cot.command)]} at the junction"
    if cot.ahead_exists:
        return _AHEAD_REASON[AheadDecision(cot.ahead_decision)].format(
            d=_gap(cot), v=kmh(cot.ahead_speed_kmh))
    return "the road ahead is clear"


def _decision(cot: CoT, rng: np.random.Generator) -> str:
    act = _FINAL_ACT[FinalDecision(cot.final_decision)].format(
        limit=kmh(cot.speed_limit_kmh), target=kmh(cot.target_speed_kmh))
    return _pick(rng, _DECISION, act=act, reason=reason(cot))


def annotate(cot: CoT, rng: np.random.Generator, cfg: ExpertConfig = DEFAULT
             ) -> dict[str, str]:
    """The six text columns of `dataset.schema.TEXT` for one CoT record. The phrasings are drawn
    from `rng` in column order (one draw per column), so the same generator state gives the same
    text. `cfg`: the expert's constants (safety distance and collision horizon in the text)."""
    safety = metres(safety_distance_m(cot.ego_speed_kmh, cfg))
    return {
        "text_light": _light(cot, rng, safety),
        "text_stop_sign": _pick(rng, _SIGN_HAZARD if cot.stop_sign_hazard else _SIGN_NONE,
                                safety=safety),
        "text_collision": _collision(cot, rng, cfg),
        "text_junction": _junction(cot, rng),
        "text_ahead": _ahead(cot, rng),
        "text_decision": _decision(cot, rng),
    }


__all__ = ["annotate", "command_words", "kmh", "metres", "reason"]
