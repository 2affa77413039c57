"""The checkpoint driver in closed loop: it loads a run, sees clips 10 ticks apart, drives
with valid controls, follows `decide` on its CoT, and the direct variant maps decisions to
target speeds."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agent.checkpoint import save_model
from agent.data import DATASET_INFO
from agent.driver import CheckpointDriver, DriverConfig, direct_target_kmh
from agent.model import DriveCoTAgent
from expert.config import ExpertConfig
from expert.cot import FinalDecision
from sim.config import WorldConfig
from sim.route import random_route
from sim.sensors.camera import rig
from sim.world import World
from tests.agent.helpers import tiny_config


def _run(tmp_path, **overrides):
    cfg = tiny_config(**overrides)
    save_model(tmp_path, DriveCoTAgent(cfg), cfg)
    h, w = cfg.image_hw
    cams = {c.id: {"x": c.x, "y": c.y, "z": c.z, "roll": c.roll, "pitch": c.pitch,
                   "yaw": c.yaw, "fov": c.fov, "width": w * 2, "height": h * 2}
            for c in rig()[: cfg.n_views]}
    (tmp_path / DATASET_INFO).write_text(json.dumps({"cameras": cams, "jpeg_quality": 80}))
    return tmp_path


def _drive(driver, ticks):
    world = World(WorldConfig(map="urban", vehicles_count=4, pedestrians_count=2))
    route = random_route(world.map, np.random.default_rng(0), 200.0)
    world.reset(0, route.points[0], float(route.heading[0]))
    driver.reset(world.map, route)
    controls = []
    for _ in range(ticks):
        controls.append(driver.step(world))
        world.step(*controls[-1])
    return controls


def test_drives_with_valid_controls_and_decides_from_its_cot(tmp_path):
    d = CheckpointDriver(_run(tmp_path), DriverConfig(every_ticks=5))
    controls = np.array(_drive(d, 30))
    assert np.all((controls[:, 0] >= 0) & (controls[:, 0] <= 1))
    assert np.all(np.abs(controls[:, 1]) <= 1) and np.all((controls[:, 2] >= 0)
                                                           & (controls[:, 2] <= 1))
    assert d.last_cot is not None and d.target_kmh == d.last_cot.target_speed_kmh
    assert sorted(d.frames) == [5, 10, 15, 20, 25]  # what later clips (10 ticks apart) need
    assert d.quality == 80 and d.size == (tiny_config().image_hw[1], tiny_config().image_hw[0])


def test_direct_variant_targets(tmp_path):
    d = CheckpointDriver(_run(tmp_path, direct_decision=True))
    _drive(d, 6)
    assert d.last_cot is None
    cfg = ExpertConfig()
    assert direct_target_kmh(FinalDecision.BRAKE, 50, 30, cfg) == 0.0
    assert direct_target_kmh(FinalDecision.SPEED_LIMIT, 50, 30, cfg) == 50
    assert direct_target_kmh(FinalDecision.CAUTIOUS_TURN, 50, 30, cfg) == cfg.cautious_turn_kmh


def test_bad_inference_rate_is_rejected():
    with pytest.raises(ValueError, match="every_ticks 3 must divide 10"):
        DriverConfig(every_ticks=3)


def test_driver_config_from_file(tmp_path):
    run = _run(tmp_path / "run")
    conf = tmp_path / "conf.json"
    conf.write_text(json.dumps({"prior_correction": True, "every_ticks": 2}))
    d = CheckpointDriver.from_config_file(run, str(conf))
    assert d.config == DriverConfig(every_ticks=2, prior_correction=True)
    assert d.alpha == d.mcfg.focal_alpha
    conf.write_text(json.dumps({"speed": 3}))
    with pytest.raises(ValueError, match=r"conf\.json: expected a JSON object of DriverConfig"):
        CheckpointDriver.from_config_file(run, str(conf))
