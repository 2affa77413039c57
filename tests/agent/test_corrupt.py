"""The CoT-corruption driver: with no errors it drives like the expert's own decisions; a
collision hazard that fires whenever the ego is at rest keeps it standing unless the creep
net moves it (the decision layer's weak point, measured in docs/results)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agent.corrupt import CorruptedExpertDriver, Corruption, corrupt
from agent.driver import DriverConfig
from expert.cot import FinalDecision
from scenarios.runner import run_route
from sim.config import WorldConfig
from sim.route import random_route
from sim.world import World


def _route_run(driver, seconds=25.0):
    cfg = WorldConfig(map="urban", vehicles_count=0, pedestrians_count=0)
    route = random_route(World(cfg).map, np.random.default_rng(4), 150.0)
    return run_route(cfg, route, driver, seed=0, max_s=seconds)


def test_clean_cot_drives_the_route():
    res = _route_run(CorruptedExpertDriver())
    assert res.results["scores"]["RC"] > 50


def test_a_hazard_at_rest_blocks_it_unless_the_creep_net_moves_it():
    stuck = Corruption(fp={"collision_hazard": 1.0}, when="rest")
    res = _route_run(CorruptedExpertDriver(stuck, DriverConfig(creep=False)))
    assert res.results["scores"]["RC"] < 1.0  # every route starts at rest: it never leaves
    creep = _route_run(CorruptedExpertDriver(stuck, DriverConfig(creep_after_s=2.0)))
    assert creep.results["scores"]["RC"] > 50  # once rolling, the at-rest error is gone


def test_corrupt_draws_per_head_and_state():
    d = CorruptedExpertDriver()
    res_world = World(WorldConfig(map="urban", vehicles_count=0, pedestrians_count=0))
    route = random_route(res_world.map, np.random.default_rng(4), 150.0)
    res_world.reset(0, route.points[0], float(route.heading[0]))
    d.reset(res_world.map, route)
    d.step(res_world)
    cot = d.expert_cot
    rng = np.random.default_rng(0)
    lit = corrupt(cot, Corruption(fp={"light_hazard": 1.0}), rng, 0.0)
    assert lit.light_hazard and lit.final_decision == FinalDecision.BRAKE
    assert corrupt(cot, Corruption(fp={"light_hazard": 1.0}, when="moving"), rng, 0.0) is cot
    ahead = corrupt(cot, Corruption(fp={"ahead_brake": 1.0}), rng, 0.0)
    assert ahead.ahead_exists and ahead.final_decision == FinalDecision.BRAKE


def test_config_file_and_bad_values(tmp_path):
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"fp": {"collision_hazard": 0.1}, "when": "rest",
                                "driver": {"creep": False}}))
    d = CorruptedExpertDriver.from_config(str(path))
    assert d.corruption.fp == {"collision_hazard": 0.1} and d.config.creep is False
    with pytest.raises(ValueError, match="head 'lights'"):
        Corruption(fp={"lights": 0.1})
    with pytest.raises(ValueError, match=r"must be in \[0, 1\]"):
        Corruption(fn={"light_hazard": 2.0})
    path.write_text(json.dumps({"rate": 1}))
    with pytest.raises(ValueError, match=r"c\.json: Corruption: unknown key 'rate' \(value 1\)"):
        CorruptedExpertDriver.from_config(str(path))
