"""Generated route sets: deterministic, scenarios on their routes, disjoint map seeds, CLI."""

from __future__ import annotations

import json
import math
from collections import Counter

import numpy as np
import pytest

from scenarios.catalog import EXCLUDED_TYPES, SCENARIO_TYPES
from scenarios.cli import main
from scenarios.registry import make_scenario
from scenarios.route_file import dense_route, read_routes, routes_to_xml, scenarios_on_route
from scenarios.route_sets import (
    BUILTIN_SETS,
    SPLIT_SEEDS,
    builtin_routes,
    generate_routes,
    scenario_types,
    type_weights,
)


@pytest.fixture(scope="module")
def routes():
    return generate_routes(4, 11, "train")


def test_catalogue_has_the_29_types():
    assert len(SCENARIO_TYPES) == 29
    assert not set(EXCLUDED_TYPES) & set(SCENARIO_TYPES)
    assert SCENARIO_TYPES["InvadingTurn"].defaults["offset"].value == 0.25
    assert SCENARIO_TYPES["SignalizedJunctionLeftTurn"].defaults[
        "source_dist_interval"].range == (25, 50)


def test_deterministic(routes):
    again = generate_routes(4, 11, "train")
    assert routes_to_xml(routes) == routes_to_xml(again)
    assert routes_to_xml(routes) != routes_to_xml(generate_routes(4, 12, "train"))


def test_routes_are_a_mix_and_scenarios_lie_on_them(routes):
    assert {r.town.split(":")[0] for r in routes} == {"urban", "residential", "rural", "highway"}
    for r in routes:
        assert 400 * 0.9 <= float(np.linalg.norm(np.diff(r.waypoints[:, :2], axis=0),
                                                 axis=1).sum()) <= 1100
        assert [p for p, _ in r.weathers] == [0.0, 100.0]
        assert r.scenarios, r.id
        assert all(s.type in SCENARIO_TYPES for s in r.scenarios)
        dense = dense_route(r, r.build_map())
        kept, dropped = scenarios_on_route(r, dense)
        assert not dropped, [d.reason for d in dropped]
        for k in kept:
            assert k.distance_m < 2.0 and k.yaw_error_deg < 10.0
        if any(s.type == "ParkingExit" for s in r.scenarios):
            assert r.scenarios[0].type == "ParkingExit"


def test_split_seed_pools_are_disjoint():
    pools = {k: set(v) for k, v in SPLIT_SEEDS.items()}
    for a in pools:
        for b in pools:
            if a < b:
                assert not pools[a] & pools[b]


def test_eval_shares_no_map_seed_with_the_others():
    towns = {name: {r.town for r in builtin_routes(name)} for name in BUILTIN_SETS}
    assert [len(builtin_routes(n)) for n in ("train", "val", "test", "eval")] == [12, 3, 3, 6]
    others = towns["train"] | towns["val"] | towns["test"]
    assert not towns["eval"] & others
    eval_seeds = {int(t.split(":")[1]) for t in towns["eval"]}
    other_seeds = {int(t.split(":")[1]) for t in others}
    assert not eval_seeds & other_seeds
    assert builtin_routes("eval") == builtin_routes("eval")


def test_unknown_split():
    with pytest.raises(ValueError, match="unknown split"):
        generate_routes(1, 0, "nope")


def test_generate_cli_writes_a_file_inspect_reads(tmp_path, capsys):
    out = tmp_path / "gen.xml"
    assert main(["generate", "--n", "2", "--seed", "3", "--out", str(out), "--split", "eval"]) == 0
    capsys.readouterr()
    assert read_routes(out) == generate_routes(2, 3, "eval")
    assert main(["inspect", str(out)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["num_routes"] == 2
    assert all(int(r["town"].split(":")[1]) >= 1000 for r in d["routes"])
    assert all(r["num_scenarios"] == len(r["scenarios"]) > 0 for r in d["routes"])


def test_types_restrict_the_scenarios_and_every_route_holds_one(tmp_path, capsys):
    assert scenario_types(" ParkingExit,HardBreakRoute") == {"ParkingExit", "HardBreakRoute"}
    only = scenario_types("ParkingExit")
    routes = generate_routes(2, 5, "train", only)
    assert len(routes) == 2
    assert all(r.scenarios for r in routes)
    assert {s.type for r in routes for s in r.scenarios} == {"ParkingExit"}
    for r in routes:  # placed only where ParkingExit finds its spot at run time
        m = r.build_map()
        for s in r.scenarios:
            sc = make_scenario(s.type, s.name, (*s.trigger_point[:2],
                                                math.radians(s.trigger_point[3])))
            sc.locate(dense_route(r, m))
            sc.parking_spot(m)
    out = tmp_path / "pe.xml"
    assert main(["generate", "--n", "1", "--seed", "5", "--out", str(out),
                 "--types", "ParkingExit"]) == 0
    capsys.readouterr()
    assert read_routes(out) == routes[:1]  # deterministic, route i independent of n


def test_types_all_changes_nothing_and_unknown_types_are_named(routes):
    assert scenario_types("all") is None and scenario_types("") is None
    assert routes_to_xml(generate_routes(2, 11, "train", scenario_types("all"))) == \
        routes_to_xml(routes[:2])
    with pytest.raises(ValueError, match="NoSuchScenario"):
        scenario_types("ParkingExit,NoSuchScenario")
    assert main(["generate", "--n", "1", "--seed", "0", "--out", "/dev/null",
                 "--types", "Nope"]) == 1


def test_generated_scenarios_are_never_left_out_at_run_time():
    """Every scenario the generator writes, on routes over all four map kinds, is placed by
    the runner with traffic (its results list none left out)."""
    from scenarios.runner import make_driver, run_spec

    routes = generate_routes(8, 21, "test")
    assert {r.town.split(":")[0] for r in routes} == {"urban", "residential", "rural", "highway"}
    for r in routes:
        res = run_spec(r, make_driver("idm"), seed=1, max_s=0.05, vehicles=20, pedestrians=10)
        assert res.results["scenarios_left_out"] == [], r.id


def test_inspect_takes_the_built_in_set_names_and_counts_types(capsys):
    assert main(["inspect", "eval"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["num_routes"] == BUILTIN_SETS["eval"][0]
    assert sum(d["scenario_types"].values()) == sum(r["num_scenarios"] for r in d["routes"])
    assert d["scenario_types"]["ParkingExit"] == 2


def test_type_weights_parse_and_name_what_is_wrong():
    assert type_weights("") is None
    assert type_weights("ControlLoss=0, HardBreakRoute=2.5") == {"ControlLoss": 0.0,
                                                                 "HardBreakRoute": 2.5}
    for bad, match in (("Nope=1", "'Nope'"), ("ControlLoss=-1", "'-1'"),
                       ("ControlLoss=x", "'x'"), ("ControlLoss", "TYPE=WEIGHT"),
                       ("ControlLoss=nan", "'nan'")):
        with pytest.raises(ValueError, match=match):
            type_weights(bad)
    assert main(["generate", "--n", "1", "--seed", "0", "--out", "/dev/null",
                 "--type-weights", "ControlLoss=-2"]) == 1


def test_type_weights_shift_the_mix_and_zero_leaves_a_type_out(routes, tmp_path, capsys):
    base = Counter(s.type for r in routes for s in r.scenarios)
    assert base["ControlLoss"] > 0 and base["HardBreakRoute"] > 0
    off = generate_routes(4, 11, "train", weights={"ControlLoss": 0.0, "HardBreakRoute": 0.0})
    types = Counter(s.type for r in off for s in r.scenarios)
    assert sum(types.values()) > 0 and not {"ControlLoss", "HardBreakRoute"} & set(types)
    heavy = generate_routes(4, 11, "train", weights={"ControlLoss": 100.0})
    assert Counter(s.type for r in heavy for s in r.scenarios)["ControlLoss"] > \
        base["ControlLoss"]
    out = tmp_path / "w.xml"
    assert main(["generate", "--n", "4", "--seed", "11", "--out", str(out),
                 "--type-weights", "ControlLoss=0,HardBreakRoute=0"]) == 0
    capsys.readouterr()
    assert routes_to_xml(read_routes(out)) == routes_to_xml(off)
