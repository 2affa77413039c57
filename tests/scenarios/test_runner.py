"""The route runner, its run log and results.json, and the replay."""

from __future__ import annotations

import itertools
import json

import cv2
import numpy as np
import pytest

from scenarios.metrics import validate_results
from scenarios.replay import ReplayMismatch, RunLog, replay
from scenarios.replay import main as replay_main
from scenarios.runner import (
    DRIVERS,
    FollowerDriver,
    config_to_dict,
    make_driver,
    run_route,
)
from sim.config import WorldConfig
from tests.scenarios.criteria_helpers import ParkedCarAhead, config, short_route

BUSY = WorldConfig(map="urban", vehicles_count=12, pedestrians_count=8, traffic_radius_m=80.0)


@pytest.fixture(scope="module")
def busy_run(tmp_path_factory):
    """The expert on an urban route with traffic and pedestrians, log written."""
    out = tmp_path_factory.mktemp("run")
    cfg = BUSY
    route = short_route("urban", 2, 120.0)
    res = run_route(cfg, route, make_driver("expert"), 5, max_s=12.0, route_id="r2",
                    town="urban:0", out_dir=out)
    return res, out


def test_results_json_written_and_valid(busy_run):
    res, out = busy_run
    d = json.loads((out / "results.json").read_text())
    validate_results(d)
    assert d == json.loads(json.dumps(res.results))
    assert d["route_id"] == "r2" and d["town"] == "urban:0" and d["driver"] == "expert"
    assert d["ticks"] == res.ticks and len(res.digests) == res.ticks + 1


def test_run_log_contents(busy_run):
    res, out = busy_run
    log = RunLog.load(out / "run_log.npz")
    assert log.meta["schema"] == "drivecot.runlog/1" and log.meta["seed"] == 5
    assert log.controls.shape == (res.ticks, 3)
    assert log.digests == res.digests
    n = log.actors["actor_count"]
    assert n.shape == (res.ticks + 1,) and n.min() > 1  # the ego and others
    assert log.actors["actor_xy"].shape == (res.ticks + 1, n.max(), 2)
    assert (log.actors["actor_id"][:, 0] == 0).all()  # the ego first
    assert log.decisions and all(d for d in log.decisions)  # the expert's CoT decisions
    cfg = WorldConfig.from_dict(log.meta["config"])
    assert cfg == BUSY and config_to_dict(cfg) == log.meta["config"]


def test_replay_gives_the_same_actor_tables_tick_by_tick(busy_run):
    res, out = busy_run
    got = [t.digest() for t in replay(out / "run_log.npz")]
    assert tuple(got) == res.digests
    log = RunLog.load(out / "run_log.npz")
    tables = list(replay(log))
    k = len(tables) // 2
    m = int(log.actors["actor_count"][k])
    np.testing.assert_allclose(tables[k].xy, log.actors["actor_xy"][k, :m], atol=1e-3)


def test_replay_detects_a_changed_control(busy_run):
    _, out = busy_run
    log = RunLog.load(out / "run_log.npz")
    controls = log.controls.copy()
    controls[10] = (1.0, 0.5, 0.0)
    bad = RunLog(log.meta, log.route, controls, log.digests, log.decisions, log.actors)
    with pytest.raises(ReplayMismatch, match="snapshot 11"):
        list(replay(bad))


def test_replay_with_scenarios_needs_them_again(tmp_path):
    route = short_route()
    res = run_route(config(), route, make_driver("follower"), 0, scenarios=[ParkedCarAhead(60)],
                    max_s=3.0, out_dir=tmp_path)
    assert tuple(t.digest() for t in replay(res.log_path, [ParkedCarAhead(60)])) == res.digests
    with pytest.raises(ReplayMismatch, match="snapshot 0"):
        list(replay(res.log_path))


def test_replay_cli_writes_a_video(busy_run, tmp_path):
    _, out = busy_run
    video = tmp_path / "run.mp4"
    assert replay_main([str(out / "run_log.npz"), "--out", str(video), "--every", "40",
                        "--width", "160", "--height", "96", "--bev-px", "128"]) == 0
    cap = cv2.VideoCapture(str(video))
    ok, frame = cap.read()
    assert ok and frame.shape[0] == 128 and frame.shape[1] > 128  # BEV + front camera
    n = 1
    while cap.read()[0]:
        n += 1
    assert n == len(range(0, RunLog.load(out / "run_log.npz").ticks + 1, 40))


def test_drivers_by_name():
    assert set(DRIVERS) >= {"expert", "follower"}
    assert isinstance(make_driver("follower"), FollowerDriver)
    assert type(make_driver("expert")).__module__ == "expert.driver"
    assert isinstance(make_driver("scenarios.runner:FollowerDriver"), FollowerDriver)
    with pytest.raises(ValueError, match="unknown driver"):
        make_driver("nobody")


def test_scenarios_package_imports_neither_expert_nor_dataset_nor_agent():
    import ast
    import pathlib

    for path in pathlib.Path("scenarios").glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            assert not any(n.split(".")[0] in ("expert", "dataset", "agent") for n in names), \
                path


def test_drivecot_run_cli_on_a_route_file(tmp_path):
    """drivecot-run end to end on a real route file with one scenario on the route."""
    from scenarios.route_file import RouteSpec, ScenarioSpec, write_routes
    from scenarios.runner import main as run_main

    route = short_route("urban", 1, 80.0)
    keys = route.points[[0, len(route) // 2, -1]]
    mid = len(route) // 3
    trigger = (*route.points[mid], 0.0, float(np.degrees(route.heading[mid])))
    spec = RouteSpec(id="7", town="urban:0", weathers=(), waypoints=np.c_[keys, np.zeros(3)],
                     scenarios=(ScenarioSpec("ControlLoss_1", "ControlLoss", trigger, {}),))
    write_routes(tmp_path / "routes.xml", [spec])
    rc = run_main(["--routes", str(tmp_path / "routes.xml"), "--route-id", "7", "--driver",
                   "follower", "--out", str(tmp_path / "out"), "--vehicles", "0",
                   "--pedestrians", "0"])
    assert rc == 0
    d = json.loads((tmp_path / "out" / "results.json").read_text())
    validate_results(d)
    assert d["route_id"] == "7" and d["town"] == "urban:0" and d["termination"] == "completed"
    meta = json.loads(str(np.load(tmp_path / "out" / "run_log.npz")["meta"]))
    assert meta["scenarios"] == ["ControlLoss_1"]  # the route's scenario was built and ran
    with pytest.raises(SystemExit):
        run_main(["--routes", str(tmp_path / "routes.xml"), "--route-id", "8", "--out",
                  str(tmp_path / "out")])


# ---- route weather and replay rigs ------------------------------------------------------------
def _two_keyframes():
    from sim.sensors.weather import Weather

    return [(0.0, Weather(sun_altitude_angle=90.0, cloudiness=0.0)),
            (100.0, Weather(sun_altitude_angle=15.0, cloudiness=80.0))]


def test_world_config_carries_a_weather_value():
    from sim.sensors.weather import Weather
    from sim.world import World

    w = Weather(sun_altitude_angle=20.0, precipitation=30.0)
    cfg = WorldConfig(map="urban", vehicles_count=0, pedestrians_count=0, weather=w)
    assert World(cfg).weather == w
    assert WorldConfig.from_dict(config_to_dict(cfg)) == cfg
    with pytest.raises(ValueError, match=r"'weather'.*NoSuchPreset"):
        WorldConfig(weather="NoSuchPreset")
    with pytest.raises(ValueError, match="weather"):
        WorldConfig(weather=3)


def test_run_route_follows_the_route_weather_keyframes(tmp_path):
    from sim.sensors.weather import PRESETS
    from sim.world import World

    route = short_route("urban", 1, 80.0)
    frames = _two_keyframes()
    world = World(config())
    res = run_route(config(), route, FollowerDriver(), 0, weathers=frames, out_dir=tmp_path,
                    world=world)
    assert res.termination == "completed"
    assert world.weather.sun_altitude_angle == pytest.approx(15.0, abs=8.0)
    assert world.weather.cloudiness == pytest.approx(80.0, abs=8.0)
    log = RunLog.load(res.log_path)
    assert log.route_pct is not None and log.route_pct[-1] > 90.0
    assert np.all(np.diff(log.route_pct) >= 0)
    from scenarios.replay import replay_worlds

    alts = [w.weather.sun_altitude_angle for _, w in replay_worlds(log)]
    assert alts[0] == pytest.approx(90.0, abs=3.0)
    assert alts[-1] == pytest.approx(15.0, abs=8.0)  # near the 100 % keyframe
    assert all(a >= b - 1e-9 for a, b in itertools.pairwise(alts))
    # the same run again: the same actor digests (deterministic)
    res2 = run_route(config(), route, FollowerDriver(), 0, weathers=frames)
    assert res2.digests == res.digests
    # no keyframes: the config's preset all along (reset restores it on a reused world)
    res3 = run_route(config(), route, FollowerDriver(), 0, max_s=2.0, world=world)
    assert res3.ticks == 40 and world.weather == PRESETS["ClearNoon"]


def test_drivecot_run_uses_the_route_weather_unless_given(tmp_path):
    from scenarios.route_file import RouteSpec, write_routes
    from scenarios.runner import main as run_main
    from sim.sensors.weather import PRESETS

    route = short_route("urban", 1, 80.0)
    keys = route.points[[0, len(route) // 2, -1]]
    spec = RouteSpec(id="3", town="urban:0", weathers=tuple(_two_keyframes()),
                     waypoints=np.c_[keys, np.zeros(3)], scenarios=())
    write_routes(tmp_path / "routes.xml", [spec])
    base = ["--routes", str(tmp_path / "routes.xml"), "--route-id", "3", "--driver", "follower",
            "--vehicles", "0", "--pedestrians", "0"]
    assert run_main([*base, "--out", str(tmp_path / "a")]) == 0
    log = RunLog.load(tmp_path / "a" / "run_log.npz")
    assert [p for p, _ in log.keyframes()] == [0.0, 100.0]
    from scenarios.replay import replay_worlds

    last = None
    for _, w in replay_worlds(log):
        last = w.weather
    assert log.route_pct[-1] > 90.0
    assert last.sun_altitude_angle == pytest.approx(15.0, abs=8.0)
    assert last.cloudiness == pytest.approx(80.0, abs=8.0)
    assert run_main([*base, "--out", str(tmp_path / "b"), "--weather", "WetSunset",
                     "--max-s", "2"]) == 0
    log_b = RunLog.load(tmp_path / "b" / "run_log.npz")
    assert log_b.meta["weathers"] is None and log_b.meta["config"]["weather"] == "WetSunset"
    assert all(w.weather == PRESETS["WetSunset"] for _, w in replay_worlds(log_b))


@pytest.fixture(scope="module")
def short_log(tmp_path_factory):
    out = tmp_path_factory.mktemp("short")
    res = run_route(config(), short_route("urban", 1, 60.0), FollowerDriver(), 0, max_s=1.0,
                    out_dir=out, weathers=_two_keyframes())
    return res.log_path


def _frames(video):
    cap = cv2.VideoCapture(str(video))
    n, shape = 0, None
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        n, shape = n + 1, frame.shape
    return n, shape


def test_replay_with_a_json_rig(short_log, tmp_path):
    rig_file = tmp_path / "rig.json"
    rig_file.write_text(json.dumps([{"id": "CAM_X", "x": 0.8, "y": 0.0, "z": 1.6, "roll": 0.0,
                                     "pitch": -5.0, "yaw": 10.0, "fov": 90.0, "width": 96,
                                     "height": 64}]))
    video = tmp_path / "rig.mp4"
    assert replay_main([str(short_log), "--out", str(video), "--sensors", str(rig_file),
                        "--every", "5", "--bev-px", "128"]) == 0
    assert video.is_file()
    n, shape = _frames(video)
    assert n == len(range(0, RunLog.load(short_log).ticks + 1, 5))
    assert shape == (128, 128 + 192, 3)  # BEV + the 96 x 64 camera scaled to 128 high


def test_replay_with_the_six_camera_rig_and_none(short_log, tmp_path):
    video = tmp_path / "six.mp4"
    assert replay_main([str(short_log), "--out", str(video), "--sensors", "rig", "--every",
                        "10", "--width", "96", "--height", "64", "--bev-px", "128"]) == 0
    n, shape = _frames(video)
    assert n == 3 and shape == (128, 128 + 3 * 96, 3)  # two rows of three 96 x 64 tiles
    assert replay_main([str(short_log), "--out", str(tmp_path / "none.mp4"), "--sensors",
                        "none", "--every", "10", "--bev-px", "128"]) == 0
    assert _frames(tmp_path / "none.mp4") == (3, (128, 128, 3))


def test_replay_rejects_a_bad_rig(short_log, tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps([{"id": "CAM_X", "x": 0.8, "y": 0.0, "z": 1.6, "fov": 0,
                                "width": 96, "height": 64}]))
    video = tmp_path / "bad.mp4"
    assert replay_main([str(short_log), "--out", str(video), "--sensors", str(bad)]) != 0
    err = capsys.readouterr().err
    assert "fov" in err and "CAM_X" in err and not video.exists()
    bad.write_text(json.dumps([{"id": "CAM_X", "x": 0.8, "y": 0.0, "z": 1.6, "zoom": 2}]))
    assert replay_main([str(short_log), "--out", str(video), "--sensors", str(bad)]) != 0
    assert "zoom" in capsys.readouterr().err
    assert replay_main([str(short_log), "--out", str(video), "--sensors", "nope"]) != 0
    assert "nope" in capsys.readouterr().err


def test_replay_rebuilds_registry_scenarios_and_the_start_pose(tmp_path):
    """A run with a scenario that moves actors and one that places the ego replays from the log
    alone: specs and start pose are logged, digests match tick by tick; a scenario that cannot
    be placed on the route is left out instead of ending the run."""
    from scenarios.registry import make_scenario
    from sim.route import random_route
    from sim.standard import standard_config
    from sim.world import World

    cfg = standard_config(vehicles=10, pedestrians=5)
    world = World(cfg)
    route = random_route(world.map, np.random.default_rng(4), 250.0)
    mid = len(route) // 3
    trig = (*route.points[mid], float(route.heading[mid]))
    scs = [make_scenario("DynamicObjectCrossing", "cross", trig),
           make_scenario("HighwayExit", "impossible", trig)]  # no highway here: left out
    res = run_route(cfg, route, make_driver("follower"), 3, scs, max_s=25.0, world=world,
                    out_dir=tmp_path)
    meta = json.loads(str(np.load(res.log_path)["meta"]))
    assert [s["name"] for s in meta["scenario_specs"]] == ["cross"]
    assert meta["start"][:2] == pytest.approx(list(route.points[0]))
    written = json.loads(res.results_path.read_text())
    validate_results(written)
    [gone] = written["scenarios_left_out"]  # recorded with its reason, not only on stderr
    assert (gone["name"], gone["type"]) == ("impossible", "HighwayExit") and gone["reason"]
    digests = [t.digest() for t in replay(res.log_path)]
    assert digests == list(res.digests)
