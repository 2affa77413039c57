"""dataset.text: six non-empty sentences, numbers filled in, seeded phrasings, reasons that
follow expert.cot.decide."""

from __future__ import annotations

import numpy as np
import pytest

from dataset import schema
from dataset.text import annotate, kmh, metres
from expert.cot import AheadDecision, CollisionActor, FinalDecision, PathClass
from sim.types import LightState, RoadOption
from tests.dataset.helpers import make_cot

FOLLOWING = dict(ahead_exists=True, ahead_decision=AheadDecision.FOLLOW_AHEAD,
                 ahead_distance_m=23.4, ahead_speed_kmh=31.6, ahead_rel_speed_kmh=-8.4,
                 ahead_ttc_s=10.03)
CASES = {
    "free": {},
    "red_light": dict(light_hazard=True, light_state=LightState.RED, ego_speed_kmh=72.0),
    "green": dict(light_state=LightState.GREEN),
    "stop_sign": dict(stop_sign_hazard=True),
    "pedestrian": dict(collision_hazard=True, collision_actor=CollisionActor.PEDESTRIAN),
    "following": FOLLOWING,
    "turn": dict(junction=True, junction_distance_m=0.0, command=RoadOption.LEFT),
    "near_junction": dict(junction_distance_m=7.26, command=RoadOption.STRAIGHT),
    "not_closing": dict(ahead_exists=True, ahead_decision=AheadDecision.SPEED_LIMIT,
                        ahead_distance_m=42.0, ahead_speed_kmh=55.0, ahead_rel_speed_kmh=15.0),
}


@pytest.mark.parametrize("name", CASES)
def test_every_column_present_and_non_empty(name):
    out = annotate(make_cot(**CASES[name]), np.random.default_rng(0))
    assert list(out) == list(schema.TEXT)
    assert all(isinstance(v, str) and len(v) > 10 and v[0].isupper() for v in out.values())
    assert not any("{" in v or "inf" in v or "nan" in v for v in out.values())


def test_numbers_appear():
    out = annotate(make_cot(**FOLLOWING), np.random.default_rng(1))
    assert "23 m" in out["text_ahead"] and "32 km/h" in out["text_ahead"]
    assert "8 km/h" in out["text_ahead"] and "10.0 s" in out["text_ahead"]
    cot = make_cot(**FOLLOWING)
    assert cot.final_decision == FinalDecision.FOLLOW_AHEAD
    assert f"{kmh(cot.target_speed_kmh)} km/h" in out["text_decision"]
    near = annotate(make_cot(**CASES["near_junction"]), np.random.default_rng(1))
    assert "7.3 m" in near["text_junction"] and "go straight" in near["text_junction"]
    red = annotate(make_cot(**CASES["red_light"]), np.random.default_rng(1))
    assert "red" in red["text_light"] and "36 m" in red["text_light"]  # 72 km/h safety box
    assert "2 s" in red["text_collision"]


def test_infinite_values_are_phrased_without_numbers():
    out = annotate(make_cot(**CASES["not_closing"]), np.random.default_rng(2))
    assert "not closing in" in out["text_ahead"] and "to collision" not in out["text_ahead"]
    far = annotate(make_cot(), np.random.default_rng(2))
    assert " m" not in far["text_junction"] and "follow the lane" in far["text_junction"]


def test_same_seed_same_text_and_seeds_vary_phrasings():
    cot = make_cot(**FOLLOWING)
    assert annotate(cot, np.random.default_rng(7)) == annotate(cot, np.random.default_rng(7))
    seen = {k: set() for k in schema.TEXT}
    for seed in range(40):
        for k, v in annotate(cot, np.random.default_rng(seed)).items():
            seen[k].add(v)
    assert all(len(v) >= 3 for v in seen.values()), {k: len(v) for k, v in seen.items()}


@pytest.mark.parametrize(("name", "words"), [
    ("red_light", ("light", "red")), ("stop_sign", ("stop sign",)),
    ("pedestrian", ("pedestrian",)), ("turn", ("turn left", "junction")),
    ("following", ("vehicle ahead", "23 m")), ("free", ("clear", "speed limit of 50 km/h")),
])
def test_decision_names_its_reason(name, words):
    text = annotate(make_cot(**CASES[name]), np.random.default_rng(3))["text_decision"]
    assert all(w in text for w in words), text


def test_all_hazards_are_reasons_and_brake():
    cot = make_cot(light_hazard=True, light_state=LightState.YELLOW, stop_sign_hazard=True,
                   collision_hazard=True, collision_actor=CollisionActor.BICYCLE, **FOLLOWING)
    text = annotate(cot, np.random.default_rng(4))["text_decision"]
    assert "brake" in text.lower() and "yellow" in text and "stop sign" in text
    assert "cyclist" in text and "vehicle ahead" not in text


def test_formatting():
    assert metres(8.44) == "8.4 m" and metres(23.6) == "24 m"
    assert kmh(-0.3) == "0" and kmh(49.6) == "50"


def test_every_collision_actor_has_words():
    rng = np.random.default_rng(0)
    for actor in CollisionActor:
        if actor == CollisionActor.NONE:
            continue
        text = annotate(make_cot(collision_hazard=True, collision_actor=actor), rng)
        assert text["text_collision"] and text["text_decision"]
    assert "obstacle" in annotate(make_cot(collision_hazard=True,
                                           collision_actor=CollisionActor.STATIC),
                                  rng)["text_collision"]


def test_a_lane_change_under_lane_follow_is_named_with_its_side():
    left = np.zeros((10, 2))
    left[:, 1] = -np.linspace(0.0, 3.5, 10)  # y right: the path moves to the left lane
    for rng_seed in range(3):  # every phrasing
        out = annotate(make_cot(path_class=PathClass.LANE_CHANGE, waypoints=left),
                       np.random.default_rng(rng_seed))["text_junction"]
        assert "change to the left lane" in out and "follow the lane" not in out
    right = annotate(make_cot(path_class=PathClass.LANE_CHANGE, waypoints=-left),
                     np.random.default_rng(0))["text_junction"]
    assert "change to the right lane" in right
    level = annotate(make_cot(path_class=PathClass.LANE_CHANGE), np.random.default_rng(0))
    assert "change lanes" in level["text_junction"]
    straight = annotate(make_cot(waypoints=left), np.random.default_rng(0))  # path: straight
    assert "follow the lane" in straight["text_junction"]
    turn = annotate(make_cot(path_class=PathClass.LANE_CHANGE, waypoints=left,
                             junction_distance_m=12.0, command=RoadOption.RIGHT),
                    np.random.default_rng(0))  # the junction's command is what it says
    assert "turn right" in turn["text_junction"] and "lane" not in turn["text_junction"]


def test_the_lane_change_words_draw_nothing_from_the_generator():
    cot = make_cot(path_class=PathClass.LANE_CHANGE, waypoints=np.full((10, 2), -2.0))
    a, b = np.random.default_rng(4), np.random.default_rng(4)
    annotate(cot, a)
    annotate(make_cot(), b)
    assert a.integers(1 << 30) == b.integers(1 << 30)
