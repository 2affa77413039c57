"""The checkpoint driver in closed loop: it loads a run, sees clips 10 ticks apart, drives
with valid controls, follows `decide` on its CoT, and the direct variant maps decisions to
target speeds."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from agent.calibration import save_calibration
from agent.checkpoint import BEST_FILE, MODEL_FILE, save_model
from agent.config import get_config
from agent.data import DATASET_INFO
from agent.decision import make_cot, prior_thresholds
from agent.driver import CheckpointDriver, CoTDriver, DriverConfig, direct_target_kmh
from agent.emergency import EmergencyConfig
from agent.model import DriveCoTAgent
from expert.config import ExpertConfig
from expert.cot import FinalDecision, decide
from expert.route_view import to_ego
from sim.config import WorldConfig
from sim.route import random_route
from sim.sensors.camera import rig
from sim.world import World
from tests.agent.helpers import tiny_config


def _run(tmp_path, base=None, **overrides):
    cfg = base or tiny_config(**overrides)
    save_model(tmp_path, DriveCoTAgent(cfg), cfg)
    h, w = cfg.image_hw
    cams = {c.id: {"x": c.x, "y": c.y, "z": c.z, "roll": c.roll, "pitch": c.pitch,
                   "yaw": c.yaw, "fov": c.fov, "width": w * 2, "height": h * 2}
            for c in rig() if not cfg.views or c.id in cfg.views}
    cams = dict(list(cams.items())[: cfg.n_views])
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
    assert direct_target_kmh(FinalDecision.FOLLOW_AHEAD, 50, 30, cfg) == 30
    # following from rest must start: at least the near-static approach speed
    assert direct_target_kmh(FinalDecision.FOLLOW_AHEAD, 50, 0, cfg) == \
        cfg.ahead.near_static_target_kmh


def test_bad_inference_rate_is_rejected():
    with pytest.raises(ValueError, match="every_ticks 3 must divide 10"):
        DriverConfig(every_ticks=3)


def test_driver_config_from_file(tmp_path):
    run = _run(tmp_path / "run")
    conf = tmp_path / "conf.json"
    conf.write_text(json.dumps({"prior_correction": True, "every_ticks": 2}))
    d = CheckpointDriver.from_config_file(run, str(conf))
    assert d.config == DriverConfig(every_ticks=2, prior_correction=True)
    assert d.thresholds == prior_thresholds(d.mcfg.focal_alpha)
    conf.write_text(json.dumps({"speed": 3}))
    with pytest.raises(ValueError, match=r"conf\.json: DriverConfig: unknown key 'speed'"):
        CheckpointDriver.from_config_file(run, str(conf))


def test_a_weights_file_is_what_loads(tmp_path):
    run = _run(tmp_path)
    cfg = tiny_config()
    other = DriveCoTAgent(cfg)
    torch.nn.init.constant_(other.gru.out.bias, 0.5)
    save_model(run, other, cfg, BEST_FILE)
    best = CheckpointDriver(run / BEST_FILE)
    assert torch.equal(best.model.gru.out.bias, other.gru.out.bias)
    assert best.run == run
    assert not torch.equal(CheckpointDriver(run).model.gru.out.bias, other.gru.out.bias)
    (run / MODEL_FILE).unlink()  # a folder with only best.pt still runs from best.pt
    assert CheckpointDriver(run / BEST_FILE).run == run
    from_folder = CheckpointDriver(run)  # as the shipped agent/weights/default: no model.pt
    assert torch.equal(from_folder.model.gru.out.bias, other.gru.out.bias)
    (run / BEST_FILE).unlink()
    with pytest.raises(FileNotFoundError, match=r"model\.pt: no such file"):
        CheckpointDriver(run)


def test_calibration_of_the_run_is_applied_unless_switched_off(tmp_path):
    run = _run(tmp_path)
    save_calibration(run, {"thresholds": {"light_hazard": -2.0}})
    assert CheckpointDriver(run).thresholds == {"light_hazard": -2.0}
    assert CheckpointDriver(run, DriverConfig(calibration=False)).thresholds is None


def test_a_frozen_trunk_runs_once_per_frame(tmp_path):
    cfg = get_config("cpu-effnet", pretrained=False, image_hw=(64, 96), pool_hw=(2, 3),
                     d_model=32, n_heads=2, ffn_dim=64, gru_hidden=16)
    run = _run(tmp_path, base=cfg)
    d = CheckpointDriver(run)
    calls = []
    trunk = d.model.backbone.trunk
    trunk.register_forward_hook(lambda m, i, o: calls.append(i[0].shape[0]))
    _drive(d, 21)
    assert calls == [3] * 5  # ticks 0, 5, ..., 20: three views, one frame each
    assert all(f.is_floating_point() and f.shape[:2] == (3, 320) for f in d.frames.values())


def _cot(**fields):
    base = make_cot(dict(light_hazard=0, light_state=0, stop_sign_hazard=0,
                         collision_hazard=0, collision_actor=0, junction=0,
                         junction_distance_m=math.inf, command=4, ahead_exists=0,
                         ahead_decision=0, path_class=0, ego_speed_kmh=0.0,
                         speed_limit_kmh=30.0, ahead_distance_m=math.inf,
                         ahead_speed_kmh=0.0, ahead_rel_speed_kmh=0.0, ahead_ttc_s=math.inf,
                         waypoints=np.zeros((10, 2)), target_point=np.array([30.0, 0.0]),
                         near_point=np.array([5.0, 0.0])))
    cot = replace(base, **fields)
    final, target = decide(cot)
    return replace(cot, final_decision=final, target_speed_kmh=target)


def test_a_stop_sign_is_cleared_by_a_full_stop(tmp_path):
    d = CheckpointDriver(_run(tmp_path))
    _drive(d, 1)
    ego = SimpleNamespace(xy=np.array([0.0, 0.0]), speed=2.0)
    sign = _cot(stop_sign_hazard=True)
    assert d._stop_sign_state(sign, ego).final_decision == FinalDecision.BRAKE  # moving
    ego.speed = 0.05
    cleared = d._stop_sign_state(sign, ego)  # the full stop clears it
    assert not cleared.stop_sign_hazard and cleared.target_speed_kmh == 30.0
    ego.xy, ego.speed = np.array([10.0, 0.0]), 5.0
    assert d._stop_sign_state(sign, ego).final_decision != FinalDecision.BRAKE
    ego.xy = np.array([30.0, 0.0])  # past stop_clear_m: the next sign counts again
    assert d._stop_sign_state(sign, ego).final_decision == FinalDecision.BRAKE


def test_creep_after_a_long_untrusted_stop_and_never_at_a_red_light(tmp_path):
    clear, occupied = (lambda: False), (lambda: True)
    for config, cot, box, creeps in (
            (DriverConfig(), _cot(collision_hazard=True), clear, True),
            (DriverConfig(creep=False), _cot(collision_hazard=True), clear, False),
            (DriverConfig(), _cot(light_hazard=True, light_state=3), clear, False),
            (DriverConfig(), _cot(light_hazard=True), clear, True),  # no red seen
            (DriverConfig(), _cot(ahead_exists=True, ahead_distance_m=3.0, ahead_decision=4),
             clear, False),
            (DriverConfig(), _cot(collision_hazard=True), occupied, False),  # LiDAR box
            (DriverConfig(creep_lidar=False), _cot(collision_hazard=True), occupied, True)):
        d = CheckpointDriver(_run(tmp_path / str(len(list(tmp_path.iterdir())))), config)
        _drive(d, 1)
        d.last_cot, d.rest_ticks = cot, 0
        asked = []
        wait = round(config.creep_after_s / d.dt)
        def ask(box=box, asked=asked) -> bool:
            asked.append(1)
            return box()

        targets = [d._creep_kmh(0.0, 0.0, ask) for _ in range(wait + 5)]
        assert targets[: wait - 1] == [0.0] * (wait - 1)
        assert (targets[-1] == config.creep_kmh) is creeps
        assert len(asked) <= 6  # the LiDAR is scanned only once the net would creep


def test_the_creep_box_sees_a_parked_car_ahead_and_not_one_beside(tmp_path):
    """The LiDAR box: a car 2 m ahead of the front bumper (or overlapping the ego's width by
    0.2 m) blocks the creep; one a lane to the side, or 8 m ahead, does not."""
    from sim.types import ActorKind

    d = CheckpointDriver(_run(tmp_path))
    world = World(WorldConfig(map="urban", vehicles_count=0, pedestrians_count=0))
    route = random_route(world.map, np.random.default_rng(0), 200.0)
    xy, h = route.points[0], float(route.heading[0])
    world.reset(0, xy, h)
    d.reset(world.map, route)
    fwd, right = np.array([math.cos(h), math.sin(h)]), np.array([-math.sin(h), math.cos(h)])
    ego = world.config.ego
    for ahead_m, side_m, blocks in ((2.0, 0.0, True), (2.0, 1.8, True), (2.0, 3.5, False),
                                    (8.0, 0.0, False)):
        world.reset(0, xy, h)
        at = xy + fwd * (ego.length_m + ahead_m) + right * side_m
        world.script_crossing(ActorKind.VEHICLE, at, at + fwd, 0.0, delay_s=100.0)
        assert d._box_occupied(world) is blocks, (ahead_m, side_m)


def test_the_creep_box_follows_the_planned_path(tmp_path):
    """With a plan that pulls out to the left (3 m over the first 10 m), a car 2 m ahead of
    the bumper and 1.8 m to the right no longer blocks the creep (the straight box holds it,
    as above), and a car on the bent path does."""
    from sim.types import ActorKind

    d = CheckpointDriver(_run(tmp_path))
    world = World(WorldConfig(map="urban", vehicles_count=0, pedestrians_count=0))
    route = random_route(world.map, np.random.default_rng(0), 200.0)
    xy, h = route.points[0], float(route.heading[0])
    fwd, right = np.array([math.cos(h), math.sin(h)]), np.array([-math.sin(h), math.cos(h)])
    ego = world.config.ego
    world.reset(0, xy, h)
    d.reset(world.map, route)
    s = np.arange(1.0, 11.0)
    d._plan(world.ego, np.stack([s, -0.3 * s], axis=1))
    for ahead_m, side_m, blocks in ((2.0, 1.8, False), (2.0, -1.8, True)):
        world.reset(0, xy, h)
        at = xy + fwd * (ego.length_m + ahead_m) + right * side_m
        world.script_crossing(ActorKind.VEHICLE, at, at + fwd, 0.0, delay_s=100.0)
        assert d._box_occupied(world) is blocks, (ahead_m, side_m)


def test_a_brake_holds_for_hold_s_over_the_next_inferences(tmp_path):
    """Inferences 0.25 s apart: a brake seen once keeps the target at 0 for hold_s, then the
    lowest target of the inferences still inside the window decides; hold_s 0 is off."""
    for hold_s, expected in ((0.5, [50.0, 0.0, 0.0, 0.0, 30.0, 30.0]),
                             (0.0, [50.0, 0.0, 50.0, 50.0, 30.0, 50.0])):
        d = CheckpointDriver(_run(tmp_path / str(hold_s)), DriverConfig(hold_s=hold_s))
        _drive(d, 1)
        d.recent = []
        held = []
        for k, target in enumerate((50.0, 0.0, 50.0, 50.0, 30.0, 50.0)):
            d.target_kmh = target
            held.append(d._held_kmh(10.0 + 0.25 * k))
        assert held == expected


def test_the_shipped_default_agent_loads_and_drives():
    """`ckpt:default`: the recipe's checkpoint, its config, dataset info and calibration,
    shipped in the package (agent/weights/default, MODEL_CARD.md says how it was made)."""
    from agent.checkpoint import DEFAULT_RUN
    from scenarios.driver_spec import make_eval_driver

    assert (DEFAULT_RUN / "MODEL_CARD.md").is_file()
    assert (DEFAULT_RUN / BEST_FILE).stat().st_size <= 20 * 2**20
    d = make_eval_driver("ckpt:default")
    assert d.run == DEFAULT_RUN and d.thresholds and d.mcfg.backbone == "effnet_lite0"
    controls = np.array(_drive(d, 12))
    assert controls.shape == (12, 3) and np.all(np.abs(controls) <= 1)
    assert d.last_cot is not None


class _BlindDriver(CoTDriver):
    """A driver whose 'CoT' sees nothing: it always wants `kmh` along its route."""

    name = "blind"

    def __init__(self, kmh: float, config: DriverConfig):
        super().__init__(config)
        self.kmh = kmh

    def _infer(self, world, kmh: float, nav) -> None:
        e = world.ego
        ahead = to_ego(self.view.route.points, e.xy, e.heading)
        ahead = ahead[ahead[:, 0] > 0.5][:10]
        self.target_kmh = self.kmh
        self._plan(e, ahead)


def _straight_start(world, length_m: float):
    """A route on the highway whose first `length_m` m stay within 0.15 m of a straight line."""
    for seed in range(50):
        route = random_route(world.map, np.random.default_rng(seed), 300.0)
        p = route.points[route.s - route.s[0] < length_m]
        u = (p[-1] - p[0]) / np.linalg.norm(p[-1] - p[0])
        if np.abs((p - p[0]) @ np.array([-u[1], u[0]])).max() < 0.15:
            return route
    raise AssertionError("no straight start")


def _blind_run(config: DriverConfig, kind, start: tuple[float, float],
               end: tuple[float, float], speed_mps: float, ticks: int):
    """The blind driver at 12 m/s on a straight highway start, and one scripted actor of
    `kind` from `start` to `end` (m ahead of the ego's centre, m to its right, at the start) at
    `speed_mps`: (collisions, the closest centre distance m, the ego's speeds m/s (ticks,))."""
    world = World(WorldConfig(map="highway", vehicles_count=0, pedestrians_count=0))
    route = _straight_start(world, 150.0)
    xy, h = route.points[0], float(route.heading[0])
    fwd, right = np.array([math.cos(h), math.sin(h)]), np.array([-math.sin(h), math.cos(h)])
    world.reset(0, xy, h, ego_speed=12.0)
    at = lambda f, r: xy + fwd * f + right * r  # noqa: E731
    world.script_crossing(kind, at(*start), at(*end), speed_mps)
    d = _BlindDriver(12.0 * 3.6, config)
    d.reset(world.map, route)
    hits, dist, speeds = 0, [], []
    for _ in range(ticks):
        hits += len(world.step(*d.step(world)))
        t = world.actors()
        dist.append(float(np.hypot(*(t.xy[t.id != 0][0] - world.ego.xy))))
        speeds.append(world.ego.speed)
    assert d.stats()["ticks"] == ticks
    return hits, min(dist), np.array(speeds), d.stats()


def test_the_emergency_brake_stops_a_blind_driver_short_of_a_standing_car():
    """A driver that sees nothing drives into a car standing 45 m ahead; with the emergency
    brake it stops about `emergency.gap_m` short of it (bumper to bumper) and stays there."""
    from sim.types import ActorKind

    car = (ActorKind.VEHICLE, (45.0, 0.0), (245.0, 0.0), 0.0)
    assert _blind_run(DriverConfig(aeb=False), *car, 160)[0] >= 1
    cfg = DriverConfig()
    hits, dist, speeds, stats = _blind_run(cfg, *car, 300)
    bumpers = dist - (4.9 + 4.6) / 2  # the ego's and the scripted car's half lengths
    assert hits == 0 and 0.5 < bumpers < cfg.emergency.gap_m + 2.0
    assert speeds[-40:].max() < 0.1
    assert stats["aeb_full_brake"] > 0 and stats["aeb_capped"] > stats["aeb_full_brake"]


def test_the_emergency_brake_tracks_a_car_that_drives_at_the_ego_speed():
    """A car 25 m ahead at the ego's 12 m/s: after its first scans the brake knows it moves and
    leaves the blind driver at its speed."""
    from sim.types import ActorKind

    _, dist, speeds, stats = _blind_run(DriverConfig(), ActorKind.VEHICLE, (25.0, 0.0),
                                        (225.0, 0.0), 12.0, 100)
    assert speeds.min() > 11.0 and dist > 20.0 and stats["aeb_full_brake"] == 0


def test_the_emergency_brake_forecasts_a_pedestrian_walking_into_the_path():
    """A pedestrian 3.5 m to the right, 16 m ahead, walks across at 2 m/s: seen only once on
    the path, the ego cannot stop (it hits it with the movers' forecast off); tracked while it
    walks towards the path, it stops in time."""
    from sim.types import ActorKind

    ped = (ActorKind.PEDESTRIAN, (16.0, 3.5), (16.0, -6.0), 2.0)
    off = DriverConfig(emergency=EmergencyConfig(movers=False))
    assert _blind_run(off, *ped, 60)[0] >= 1
    hits, _, speeds, _ = _blind_run(DriverConfig(), *ped, 60)
    assert hits == 0 and speeds.min() < 12.0
