"""The route runner, its run log and results.json, and the replay."""

from __future__ import annotations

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
    config_from_dict,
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
    cfg = config_from_dict(log.meta["config"])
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


def test_scenarios_package_does_not_import_expert():
    import ast
    import pathlib

    for path in pathlib.Path("scenarios").glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            assert not any(n.split(".")[0] == "expert" for n in names), path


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
