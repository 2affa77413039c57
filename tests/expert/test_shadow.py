"""The expert in shadow: it labels every tick of another driver's drive with its own CoT,
takes over in a beta share of segments, and counts the driver's heads against its own."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from expert.driver import ExpertDriver
from expert.policy import Expert
from expert.shadow import HeadAgreement, ShadowExpert, merge
from sim.route import random_route
from tests.expert.helpers import small_world


class Coast:
    """A driver that rolls straight with no throttle and no CoT."""

    name = "coast"

    def reset(self, world_map, route):
        self.resets = getattr(self, "resets", 0) + 1

    def step(self, world):
        return (0.0, 0.0, 0.0)


class Liar(ExpertDriver):
    """The expert, whose CoT always claims a red-light hazard."""

    def step(self, world):
        control = super().step(world)
        self.last_cot = replace(self.last_cot, light_hazard=True)
        return control


def _drive(driver, ticks=60, seed=0):
    world = small_world(vehicles=4)
    route = random_route(world.map, np.random.default_rng(seed), 200.0)
    world.reset(seed, route.points[0], float(route.heading[0]), ego_speed=5.0)
    driver.reset(world.map, route)
    out = []
    for _ in range(ticks):
        control = driver.step(world)
        out.append((control, driver.last_cot, getattr(driver, "expert_drove", None)))
        world.step(*control)
    return world, route, out


def test_the_driver_drives_and_the_expert_labels_with_its_own_state():
    shadow = ShadowExpert(Coast(), beta=0.0)
    _, route, out = _drive(shadow)
    assert all(c == (0.0, 0.0, 0.0) and not drove for c, _, drove in out)
    assert all(cot is not None for _, cot, _ in out) and shadow.driver.resets == 1
    # the labels are those of an expert that stepped every tick on the same states
    ref_world = small_world(vehicles=4)
    ref_world.reset(0, route.points[0], float(route.heading[0]), ego_speed=5.0)
    ref = Expert(ref_world.map, route)
    for control, cot, _ in out:
        _, want = ref.step(ref_world)
        assert want.final_decision == cot.final_decision
        assert np.allclose(want.waypoints, cot.waypoints)
        ref_world.step(*control)


def test_beta_one_is_the_expert_and_beta_mixes_by_segments():
    _, _, full = _drive(ShadowExpert(Coast(), beta=1.0))
    _, _, expert = _drive(ExpertDriver())
    assert [c for c, _, _ in full] == [tuple(c) for c, _, _ in expert]
    _, _, half = _drive(ShadowExpert(Coast(), beta=0.5, segment_s=(0.5, 0.5), seed=3), 200)
    drove = np.array([d for _, _, d in half])
    switches = np.flatnonzero(drove[1:] != drove[:-1]) + 1
    assert 0 < drove.mean() < 1 and np.all(switches % 10 == 0)  # whole 0.5 s segments
    _, _, again = _drive(ShadowExpert(Coast(), beta=0.5, segment_s=(0.5, 0.5), seed=3), 200)
    assert [d for _, _, d in again] == drove.tolist()


def test_agreement_counts_a_lying_head_as_false_positives():
    agreement = HeadAgreement()
    shadow = ShadowExpert(Liar(), label="driver", agreement=agreement)
    _, _, out = _drive(shadow, 40)
    assert all(cot.light_hazard for _, cot, _ in out)  # the driver's CoT is kept
    t = agreement.to_dict()
    light = t["light_hazard"]["all"]
    assert light["fp"] + light["tp"] == 40 and light["precision"] < 1.0 and light["recall"] in (
        None, 1.0)
    assert t["junction"]["all"]["fp"] == t["junction"]["all"]["fn"] == 0  # the rest agrees
    both = merge([t, t])
    assert both["light_hazard"]["all"]["fp"] == 2 * light["fp"]
    assert both["light_hazard"]["moving"]["tn"] == 2 * t["light_hazard"]["moving"]["tn"]


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match=r"beta 1\.5"):
        ShadowExpert(Coast(), beta=1.5)
    with pytest.raises(ValueError, match="label 'x'"):
        ShadowExpert(Coast(), label="x")
