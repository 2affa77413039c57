"""Closed-loop evaluation: scenario attribution, the summary and its validator, drivecot-eval
end to end (results, summary, markdown, video, workers), driver resolution."""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from agent import evaluate as ev
from scenarios import driver_spec
from scenarios.agent_driver import AgentDriver
from scenarios.criteria import INFRACTION_KINDS, Infraction
from scenarios.drivers import IDMDriver
from scenarios.evaluation import (
    RouteOutcome,
    ScenarioActivity,
    eval_summary,
    summary_markdown,
    validate_eval_summary,
)
from scenarios.metrics import route_results, summarize, validate_results, validate_summary
from scenarios.route_file import RouteSpec, ScenarioSpec, write_routes
from tests.scenarios.criteria_helpers import short_route

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "leaderboard_agent.py"


# ---- attribution -------------------------------------------------------------------------------
def _sc(typ: str) -> SimpleNamespace:
    return SimpleNamespace(TYPE=typ, triggered=False, finished=False, t_trigger=None)


def _drive(activity: ScenarioActivity, scenarios, events: dict[float, tuple]) -> None:
    """Call the hook at 20 Hz up to 10 s; at time t, events[t] = (index, "start" | "end")."""
    for k in range(201):
        t = round(k * 0.05, 2)
        if t in events:
            i, what = events[t]
            if what == "start":
                scenarios[i].triggered, scenarios[i].t_trigger = True, t
            else:
                scenarios[i].finished = True
        activity(SimpleNamespace(t=t), None, scenarios, (0.0, 0.0, 0.0))


def test_infractions_go_to_the_scenario_active_at_the_time():
    a = ScenarioActivity()
    scs = [_sc("HardBreakRoute"), _sc("ControlLoss"), _sc("PedestrianCrossing")]
    _drive(a, scs, {1.0: (0, "start"), 3.0: (0, "end"), 5.0: (1, "start"), 6.0: (2, "start")})
    assert a.types == ["HardBreakRoute", "ControlLoss", "PedestrianCrossing"]
    assert a.start == [1.0, 5.0, 6.0] and a.end == [3.0, None, None]
    assert a.active_at(0.5) is None
    assert a.active_at(2.0) == "HardBreakRoute" and a.active_at(3.05) == "HardBreakRoute"
    assert a.active_at(4.0) is None
    assert a.active_at(5.5) == "ControlLoss" and a.active_at(7.0) == "PedestrianCrossing"
    got = a.attribute([{"kind": "collisions_vehicle", "t_s": 2.0},
                       {"kind": "outside_route_lanes", "t_s": 2.0},
                       {"kind": "red_light", "t_s": 4.0}])
    assert got == ["HardBreakRoute", None, None]


# ---- the summary -------------------------------------------------------------------------------
def _results(rid: str, infractions: list[Infraction], rc: float, termination: str) -> dict:
    return route_results(rid, "urban:0", 0, "idm", infractions, rc, termination, 60.0, 1.0, 1200,
                         500.0, 500.0 * rc / 100)


def _outcomes() -> list[RouteOutcome]:
    hit = Infraction("collisions_vehicle", 12.0, (0.0, 0.0), (7,))
    red = Infraction("red_light", 30.0, (5.0, 0.0))
    slow = Infraction("min_speed_infractions", 60.0, (9.0, 0.0), value=50.0)
    a = RouteOutcome(_results("a", [hit, red, slow], 100.0, "completed"),
                     ("HardBreakRoute", "ControlLoss"), ("HardBreakRoute", None, None),
                     "routes/a/results.json")
    b = RouteOutcome(_results("b", [], 40.0, "vehicle_blocked"), ("ControlLoss",), (),
                     "routes/b/results.json")
    b.results["scenarios_left_out"] = [{"name": "ParkingExit_1", "type": "ParkingExit",
                                        "reason": "no free parking spot"}]
    a.results["driver_stats"] = {"ticks": 1200, "creep": 30, "aeb_full_brake": 6}
    b.results["driver_stats"] = {"ticks": 800, "creep": 10, "aeb_full_brake": 0}
    return [a, b]


def test_eval_summary_means_counts_and_per_scenario_type():
    outs = _outcomes()
    s = eval_summary(outs, "idm", "eval", 3, failed=[("c", "Traceback...\nValueError: boom")])
    validate_eval_summary(s)
    g = s["global"]
    ds_a = 100.0 * 0.6 * 0.7 * (1 - 0.3 * 0.5)
    assert g["DS"] == pytest.approx((ds_a + 40.0) / 2) and g["RC"] == pytest.approx(70.0)
    assert g["n_routes"] == 2 and g["routes"] == ["a", "b"]
    assert g["infraction_counts"]["collisions_vehicle"] == 1
    assert g["infractions_per_km"]["red_light"] == pytest.approx(1 / 0.7)
    hb, cl = s["scenario_types"]["HardBreakRoute"], s["scenario_types"]["ControlLoss"]
    assert hb["routes"] == 1 and hb["DS"] == pytest.approx(ds_a)
    assert cl["routes"] == 2 and cl["DS"] == pytest.approx(g["DS"])
    assert hb["infraction_counts"]["collisions_vehicle"] == 1
    assert sum(cl["infraction_counts"].values()) == 0
    assert s["unattributed_infraction_counts"]["red_light"] == 1
    assert s["unattributed_infraction_counts"]["min_speed_infractions"] == 1
    assert s["routes"][0]["infractions"][0] == {"kind": "collisions_vehicle", "t_s": 12.0,
                                                "scenario": "HardBreakRoute"}
    assert s["failed"] == [{"route_id": "c", "error": "Traceback...\nValueError: boom"}]
    assert s["scenarios_left_out"] == [{"route_id": "b", "name": "ParkingExit_1",
                                        "type": "ParkingExit", "reason": "no free parking spot"}]
    md = summary_markdown(s)
    assert "| b | ParkingExit_1 | ParkingExit | no free parking spot |" in md
    assert "| DS | RC | IS |" in md and f"| {g['DS']:.2f} | 70.00 |" in md
    assert "| HardBreakRoute | 1 |" in md and "- c: ValueError: boom" in md
    assert "| red_light | 1 | 1.43 |" in md
    assert s["driver_stats"] == {"ticks": 2000, "creep": 40, "aeb_full_brake": 6}
    assert "| creep | 40 | 2.00 % |" in md and "| aeb_full_brake | 6 | 0.30 % |" in md


@pytest.mark.parametrize(("path", "value", "match"), [
    (("schema",), "drivecot.eval/0", "schema"),
    (("seed",), "0", r"summary.seed = '0' must be int"),
    (("global", "DS"), 120.0, "scores out of range"),
    (("routes", 0, "infractions", 0, "scenario"), "ParkingExit", "did not run"),
    (("routes", 0, "infraction_counts", "red_light"), 0, "do not add up"),
    (("scenario_types", "HardBreakRoute", "infraction_counts", "red_light"), 1,
     "red_light counts do not add up"),
    (("unattributed_infraction_counts", "route_dev"), -1, "a count >= 0"),
    (("failed",), [{"route_id": "c"}], r"failed\[0\] missing key 'error'"),
    (("scenarios_left_out", 0, "reason"), None, r"scenarios_left_out\[0\].reason"),
])
def test_validate_eval_summary_names_what_is_wrong(path, value, match):
    s = copy.deepcopy(eval_summary(_outcomes(), "idm", "eval", 0))
    d = s
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value
    with pytest.raises(ValueError, match=match):
        validate_eval_summary(s)


def test_validate_summary():
    outs = _outcomes()
    s = summarize([o.results for o in outs])
    validate_summary(s)
    validate_summary(summarize([]))
    for key, value, match in [("n_routes", 3, "do not add up"), ("IS", -0.1, "out of range"),
                              ("extra", 1, "unknown keys"), ("terminations", {"done": 2}, "done")]:
        bad = {**s, key: value}
        with pytest.raises(ValueError, match=match):
            validate_summary(bad)
    with pytest.raises(ValueError, match="missing key 'routes'"):
        validate_summary({k: v for k, v in s.items() if k != "routes"})


# ---- drivers by --agent ------------------------------------------------------------------------
def test_make_eval_driver_resolves_every_form(monkeypatch):
    assert isinstance(ev.make_eval_driver("idm"), IDMDriver)
    assert isinstance(ev.make_eval_driver("scenarios.drivers:IDMDriver"), IDMDriver)
    assert isinstance(ev.make_eval_driver(f"file:{EXAMPLE}"), AgentDriver)
    d = ev.make_eval_driver("tests.scenarios.test_agent_api:StandStill", "conf.json")
    assert isinstance(d, AgentDriver) and d.config_path == "conf.json"
    for bad, match in [("nobody", "one of"), ("file:", "needs a path"),
                       ("scenarios.drivers:Nope", "Nope")]:
        with pytest.raises(ev.DriverSpecError, match=match):
            ev.make_eval_driver(bad)


def test_ckpt_driver_is_imported_lazily_with_a_clear_error(monkeypatch):
    monkeypatch.setattr(driver_spec, "CHECKPOINT_DRIVER",
                        "agent.no_such_driver:CheckpointDriver")
    with pytest.raises(ev.DriverSpecError, match=r"ckpt:run/best.pt needs agent.no_such_driver"):
        ev.make_eval_driver("ckpt:run/best.pt")


def test_evaluate_module_does_not_import_torch():
    import ast

    tree = ast.parse(Path(ev.__file__).read_text())
    names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert not any(n.split(".")[0] == "torch" for n in names)


# ---- drivecot-eval end to end ------------------------------------------------------------------
@pytest.fixture(scope="module")
def routes_xml(tmp_path_factory) -> Path:
    """Two short urban routes; the first with a ControlLoss on it."""
    specs = []
    for i, seed in enumerate((1, 3)):
        route = short_route("urban", seed, 80.0)
        keys = route.points[[0, len(route) // 2, -1]]
        mid = len(route) // 3
        trigger = (*route.points[mid], 0.0, float(np.degrees(route.heading[mid])))
        scs = [ScenarioSpec("ControlLoss_1", "ControlLoss", trigger, {})] if i == 0 else []
        specs.append(RouteSpec(id=f"r{i}", town="urban:0", weathers=(),
                               waypoints=np.c_[keys, np.zeros(3)], scenarios=scs))
    path = tmp_path_factory.mktemp("routes") / "routes.xml"
    write_routes(path, specs)
    return path


ARGS = ["--vehicles", "0", "--pedestrians", "0"]


@pytest.fixture(scope="module")
def idm_eval(routes_xml, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("eval") / "idm"
    assert ev.main(["--agent", "idm", "--routes", str(routes_xml), "--out", str(out), *ARGS]) == 0
    return out


def test_eval_writes_results_summary_and_table(idm_eval):
    s = json.loads((idm_eval / "summary.json").read_text())
    validate_eval_summary(s)
    assert s["driver"] == "idm" and s["global"]["routes"] == ["r0", "r1"]
    for r in s["routes"]:
        res = json.loads((idm_eval / r["results"]).read_text())
        validate_results(res)
        assert (res["route_id"], res["driver"], res["scores"]["DS"]) == (r["route_id"], "idm",
                                                                         r["DS"])
        assert (idm_eval / "routes" / r["route_id"] / "run_log.npz").is_file()
    assert [r["scenario_types"] for r in s["routes"]] == [["ControlLoss"], []]
    assert s["scenario_types"]["ControlLoss"]["routes"] == 1
    assert s["global"]["DS"] == pytest.approx(np.mean([r["DS"] for r in s["routes"]]))
    md = (idm_eval / "summary.md").read_text()
    assert md.startswith("# Closed-loop evaluation: `idm`") and "| r1 | urban:0 |" in md
    assert set(s["global"]["infraction_counts"]) == set(INFRACTION_KINDS)


def test_eval_with_two_workers_gives_the_same_results(idm_eval, routes_xml, tmp_path):
    out = tmp_path / "w2"
    assert ev.main(["--agent", "idm", "--routes", str(routes_xml), "--out", str(out),
                    "--workers", "2", *ARGS]) == 0
    one = json.loads((idm_eval / "summary.json").read_text())
    two = json.loads((out / "summary.json").read_text())
    for r in (one, two):
        for x in r["routes"]:
            x.pop("wall_s")
    assert one["routes"] == two["routes"] and one["global"] == two["global"]


def test_eval_of_the_example_agent_with_video_and_route_ids(routes_xml, tmp_path):
    out = tmp_path / "ex"
    assert ev.main(["--agent", f"file:{EXAMPLE}", "--routes", str(routes_xml), "--out", str(out),
                    "--route-ids", "r1", "--max-s", "1.0", "--video", "--video-every", "5",
                    *ARGS]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["global"]["routes"] == ["r1"] and s["routes"][0]["termination"] == "max_time"
    cap = cv2.VideoCapture(str(out / "routes" / "r1" / "run.mp4"))
    frames = 0
    while cap.read()[0]:
        frames += 1
    assert frames == len(range(0, 21, 5))


def test_eval_reports_bad_arguments(routes_xml, tmp_path, capsys):
    bad = tmp_path / "agent.py"
    bad.write_text("x = 1\n")
    cases = [(["--agent", f"file:{bad}"], "no get_entry_point"),
             (["--agent", "idm", "--route-ids", "zz"], "--route-ids ['zz'] not in"),
             (["--agent", "nobody"], "one of")]
    for args, match in cases:
        rc = ev.main([*args, "--routes", str(routes_xml), "--out", str(tmp_path / "o")])
        assert rc == 2 and match in capsys.readouterr().err
    assert ev.main(["--agent", "idm", "--routes", "nowhere.xml", "--out",
                    str(tmp_path / "o")]) == 2
    assert "neither a built-in set" in capsys.readouterr().err


def test_a_failing_route_is_listed_and_sets_the_exit_status(routes_xml, tmp_path, capsys):
    out = tmp_path / "f"
    rc = ev.main(["--agent", "tests.scenarios.test_evaluate:Exploding", "--routes",
                  str(routes_xml), "--out", str(out), "--route-ids", "r0", *ARGS])
    assert rc == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["failed"] == []  # the agent failed, not the evaluation: the route is scored
    g = s["global"]
    assert g["n_routes"] == 1 and g["terminations"] == {"agent_crashed": 1}
    assert 0.0 < g["RC"] < 100.0  # what it drove in its first second counts, as in the LB
    r = json.loads((out / "routes/r0/results.json").read_text())
    validate_results(r)
    assert r["termination"] == "agent_crashed"
    assert r["failure_message"] == "RuntimeError: kaboom" and 1.0 < r["duration_s"] < 1.2


def test_a_simulation_failure_counts_as_a_crashed_route_in_the_means(routes_xml, tmp_path,
                                                                     monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("the world fell over")

    monkeypatch.setattr(ev, "run_spec", broken)
    out = tmp_path / "sim"
    rc = ev.main(["--agent", "idm", "--routes", str(routes_xml), "--out", str(out),
                  "--route-ids", "r0", *ARGS])
    assert rc == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["failed"][0]["route_id"] == "r0" and "the world fell over" in s["failed"][0]["error"]
    g = s["global"]  # counted as the leaderboard counts a crashed route: in the means, 0
    assert g["n_routes"] == 1 and g["terminations"] == {"crashed": 1}
    assert (g["DS"], g["RC"]) == (0.0, 0.0)
    crashed = json.loads((out / "routes/r0/results.json").read_text())
    validate_results(crashed)
    assert crashed["termination"] == "crashed" and crashed["scores"]["DS"] == 0.0


class Sleeper(IDMDriver):
    """An IDM driver that stops answering after a second."""

    def step(self, world):
        if world.t > 1.0:
            time.sleep(3600)
        return super().step(world)


def test_a_driver_that_hangs_is_stopped_by_the_timeout_and_scored(routes_xml, tmp_path):
    out = tmp_path / "hang"
    t0 = time.monotonic()
    rc = ev.main(["--agent", "tests.scenarios.test_evaluate:Sleeper", "--routes",
                  str(routes_xml), "--out", str(out), "--route-ids", "r0", "--timeout", "2",
                  *ARGS])
    assert rc == 1 and time.monotonic() - t0 < 2 + 10
    r = json.loads((out / "routes/r0/results.json").read_text())
    assert r["termination"] == "agent_crashed"
    assert r["failure_message"] == "DriverTimeout: the driver's step took longer than 2 s"


def test_a_rerun_resumes_keeping_finished_routes_and_refuses_another_plan(idm_eval, routes_xml,
                                                                           tmp_path, capfd):
    import shutil

    out = tmp_path / "resumed"
    shutil.copytree(idm_eval, out)
    (out / "routes/r1/outcome.json").unlink()  # as if the run had stopped inside r1
    kept = (out / "routes/r0/results.json").stat().st_mtime_ns
    assert ev.main(["--agent", "idm", "--routes", str(routes_xml), "--out", str(out),
                    *ARGS]) == 0
    assert "1 done before" in capfd.readouterr().err
    assert (out / "routes/r0/results.json").stat().st_mtime_ns == kept  # not run again
    a, b = (json.loads((d / "summary.json").read_text()) for d in (idm_eval, out))
    assert "incomplete" not in b
    assert [(r["route_id"], r["DS"], r["RC"]) for r in a["routes"]] == \
        [(r["route_id"], r["DS"], r["RC"]) for r in b["routes"]]
    with pytest.raises(SystemExit, match=r"planned differently \(seed: 0 -> 5\)"):
        ev.main(["--agent", "idm", "--routes", str(routes_xml), "--out", str(out), "--seed",
                 "5", *ARGS])


class Interrupted(IDMDriver):
    """An IDM driver whose second route is interrupted (Ctrl-C) after a second."""

    routes = 0  # routes started in this process

    def reset(self, world_map, route):
        Interrupted.routes += 1
        super().reset(world_map, route)

    def step(self, world):
        if world.t > 1.0 and Interrupted.routes >= 2:
            raise KeyboardInterrupt
        return super().step(world)


def test_an_interrupted_evaluation_leaves_a_summary_marked_incomplete(routes_xml, tmp_path):
    out = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        ev.main(["--agent", "tests.scenarios.test_evaluate:Interrupted", "--routes",
                 str(routes_xml), "--out", str(out), *ARGS])
    s = json.loads((out / "summary.json").read_text())
    assert s["incomplete"] == {"done": 1, "planned": 2} and s["global"]["routes"] == ["r0"]
    assert "Incomplete: 1 of 2 routes done" in (out / "summary.md").read_text()


class Exploding(IDMDriver):
    """An IDM driver whose step raises after a second."""

    def step(self, world):
        if world.t > 1.0:
            raise RuntimeError("kaboom")
        return super().step(world)


def test_repetitions_run_each_route_with_the_next_seeds(idm_eval, routes_xml, tmp_path):
    out = tmp_path / "reps"
    assert ev.main(["--agent", "idm", "--routes", str(routes_xml), "--out", str(out),
                    "--repetitions", "2", "--seed", "0", *ARGS]) == 0
    s = json.loads((out / "summary.json").read_text())
    validate_eval_summary(s)
    assert s["repetitions"] == 2 and s["seed"] == 0
    assert s["global"]["routes"] == ["r0_rep0", "r0_rep1", "r1_rep0", "r1_rep1"]
    seeds = [json.loads((out / r["results"]).read_text())["seed"] for r in s["routes"]]
    assert seeds == [0, 1, 0, 1]
    assert s["global"]["DS"] == pytest.approx(np.mean([r["DS"] for r in s["routes"]]))
    single = {r["route_id"]: r for r in json.loads((idm_eval / "summary.json").read_text())[
        "routes"]}
    for r in s["routes"][::2]:  # repetition 0 is the single run (seed 0)
        one = single[r["route_id"].removesuffix("_rep0")]
        assert (r["DS"], r["RC"], r["km_driven"]) == (one["DS"], one["RC"], one["km_driven"])
    assert "2 repetitions of each route (seeds 0-1)" in (out / "summary.md").read_text()


def test_repetitions_below_one_are_refused(routes_xml, tmp_path, capsys):
    assert ev.main(["--agent", "idm", "--routes", str(routes_xml), "--out",
                    str(tmp_path / "x"), "--repetitions", "0"]) == 2
    assert "--repetitions 0: must be at least 1" in capsys.readouterr().err


def test_a_cot_driver_is_shadowed_by_the_expert_per_head(routes_xml, tmp_path):
    """A driver whose CoT always claims a red light: the shadow expert's counts show it, in
    each route's cot_on_policy.json, summary.json and summary.md; --no-shadow leaves it out."""
    out = tmp_path / "liar"
    agent = "tests.expert.test_shadow:Liar"
    assert ev.main(["--agent", agent, "--routes", str(routes_xml), "--out", str(out),
                    *ARGS]) == 0
    s = json.loads((out / "summary.json").read_text())
    validate_eval_summary(s)
    light = s["cot_on_policy"]["light_hazard"]
    per_route = [json.loads((out / "routes" / r / "cot_on_policy.json").read_text())
                 for r in ("r0", "r1")]
    assert light["all"]["fp"] == sum(r["light_hazard"]["all"]["fp"] for r in per_route) > 0
    assert light["all"]["fn"] == 0 and light["all"]["precision"] < 1.0
    assert s["cot_on_policy"]["junction"]["all"]["fp"] == 0  # the rest is the expert's own
    assert "## CoT heads on policy" in (out / "summary.md").read_text()
    plain = tmp_path / "plain"
    assert ev.main(["--agent", agent, "--routes", str(routes_xml), "--out", str(plain),
                    "--no-shadow", *ARGS]) == 0
    assert "cot_on_policy" not in json.loads((plain / "summary.json").read_text())
