"""Route files: the real Leaderboard 2.0 devtest file, round trips, malformed files, towns,
the trigger-on-route rule and `drivecot-routes inspect`."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from scenarios.cli import main
from scenarios.route_file import (
    ParamValue,
    RouteFileError,
    RouteSpec,
    ScenarioSpec,
    read_routes,
    routes_to_xml,
    scenarios_on_route,
    town_map,
    write_routes,
)
from sim.route import Route
from sim.sensors.weather import PRESETS

DEVTEST = Path(__file__).resolve().parents[3] / "shared/reference/leaderboard2/routes_devtest.xml"
if not DEVTEST.exists():
    DEVTEST = Path("/work/shared/reference/leaderboard2/routes_devtest.xml")


@pytest.fixture(scope="module")
def devtest() -> list[RouteSpec]:
    return read_routes(DEVTEST)


def test_devtest_parses_completely(devtest):
    assert [r.id for r in devtest] == ["0", "1"]
    assert all(r.town == "Town12" for r in devtest)
    assert [len(r.waypoints) for r in devtest] == [35, 27]
    assert [len(r.scenarios) for r in devtest] == [68, 51]
    np.testing.assert_allclose(devtest[0].waypoints[0], [983.5, 5382.2, 371.0])
    np.testing.assert_allclose(devtest[1].waypoints[-1], [-1491.9, 5323.3, 377.0])
    for r in devtest:
        assert [p for p, _ in r.weathers] == [0.0, 100.0]
        assert r.weathers[0][1].sun_altitude_angle == 90.0
        assert r.weathers[1][1].sun_altitude_angle == 15.0
        assert r.weathers[1][1].fog_density == 2.0
    s = devtest[0].scenarios[1]
    assert (s.name, s.type) == ("SignalizedJunctionLeftTurn_1", "SignalizedJunctionLeftTurn")
    assert s.trigger_point == (571.1, 5579.4, 370.0, 180.0)
    assert s.params["flow_speed"] == ParamValue(value=16.6)
    assert s.params["source_dist_interval"] == ParamValue(range=(30, 65))
    pe = devtest[0].scenarios[0]
    assert pe.params == {"direction": ParamValue(value="right"),
                         "front_vehicle_distance": ParamValue(value=9),
                         "behind_vehicle_distance": ParamValue(value=9)}
    dyn = devtest[0].scenarios[24]
    assert dyn.params["blocker_model"].value == "static.prop.advertisement"
    kinds = {p.kind for r in devtest for sc in r.scenarios for p in sc.params.values()}
    assert kinds == {"value", "range"}  # the devtest file has no point parameters
    n_params = sum(len(sc.params) for r in devtest for sc in r.scenarios)
    assert n_params == 2 + 5 + 5 + 7 + 7 + 16 + 36 + 17 + 14 + 2 + 7 + 4 + 17  # grep counts


POINT_FILE = """<routes>
  <route id="7" town="urban:3">
    <waypoints><position x="1" y="2" z="0"/><position x="50.5" y="2" z="0"/></waypoints>
    <scenarios>
      <scenario name="EnterActorFlow_1" type="EnterActorFlow">
        <trigger_point x="1" y="2" z="0" yaw="0"/>
        <start_actor_flow x="10" y="-3.5" z="0.5" yaw="90"/>
        <source_dist_interval from="20" to="50.5"/>
        <flow_speed value="10"/>
        <flag value="True"/>
      </scenario>
    </scenarios>
  </route>
</routes>
"""


def test_all_three_param_forms(tmp_path):
    p = tmp_path / "points.xml"
    p.write_text(POINT_FILE)
    (r,) = read_routes(p)
    assert r.weathers[0][0] == 0.0 and len(r.weathers) == 1  # leaderboard's base weather
    params = r.scenarios[0].params
    assert params["start_actor_flow"] == ParamValue(point=(10.0, -3.5, 0.5), extra=(("yaw", 90),))
    assert params["source_dist_interval"].range == (20, 50.5)
    assert params["flow_speed"].value == 10 and isinstance(params["flow_speed"].value, int)
    assert params["flag"].value is True
    assert [v.kind for v in params.values()] == ["point", "range", "value", "value"]
    assert read_routes_roundtrip(tmp_path, [r]) == [r]


def read_routes_roundtrip(tmp_path: Path, routes: list[RouteSpec]) -> list[RouteSpec]:
    out = tmp_path / "rt.xml"
    write_routes(out, routes)
    return read_routes(out)


def test_round_trip(tmp_path, devtest):
    assert read_routes_roundtrip(tmp_path, devtest) == devtest
    w = PRESETS["SoftRainNight"]
    spec = RouteSpec("x", "rural:4", [(0.0, PRESETS["ClearNoon"]), (62.5, w)],
                     np.array([[0.125, 1 / 3, 0.0], [100.0, -2.0, 1.5]]),
                     [ScenarioSpec("A_1", "ControlLoss", (1.0, 2.0, 0.0, -179.9),
                                   {"p": ParamValue(point=(1.0, 2.0, 3.0)),
                                    "q": ParamValue(value="a & <b>")})])
    assert read_routes_roundtrip(tmp_path, [spec]) == [spec]
    assert routes_to_xml([spec]) == routes_to_xml(read_routes_roundtrip(tmp_path, [spec]))


BAD = {
    "missing": ("""<routes>
  <route id="0" town="urban:0">
    <waypoints>
      <position x="1" y="2" z="0"/>
      <position x="3" z="0"/>
    </waypoints>
  </route>
</routes>""", 5, "position", "y", "missing"),
    "non_numeric": ("""<routes>
  <route id="0" town="urban:0">
    <waypoints><position x="1" y="2" z="0"/></waypoints>
    <scenarios>
      <scenario name="A" type="ControlLoss">
        <trigger_point x="1" y="2" z="0" yaw="north"/>
      </scenario>
    </scenarios>
  </route>
</routes>""", 6, "trigger_point", "yaw", "'north' is not a number"),
    "range": ("""<routes>
  <route id="0" town="urban:0">
    <waypoints><position x="1" y="2" z="0"/></waypoints>
    <scenarios>
      <scenario name="A" type="X">
        <trigger_point x="1" y="2" z="0" yaw="0"/>
        <source_dist_interval from="20" to="far"/>
      </scenario>
    </scenarios>
  </route>
</routes>""", 7, "source_dist_interval", "to", "not a number"),
    "weather": ("""<routes>
  <route id="0" town="urban:0">
    <weathers>
      <weather route_percentage="0" cloudiness="lots"/>
    </weathers>
    <waypoints><position x="1" y="2" z="0"/></waypoints>
  </route>
</routes>""", 4, "weather", "cloudiness", "not a number"),
    "no_town": ("""<routes>

  <route id="0">
  </route>
</routes>""", 3, "route", "town", "missing"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_malformed_names_line_element_attribute(tmp_path, case):
    text, line, element, attribute, problem = BAD[case]
    p = tmp_path / f"{case}.xml"
    p.write_text(text)
    with pytest.raises(RouteFileError) as ei:
        read_routes(p)
    e = ei.value
    assert (e.line, e.element, e.attribute) == (line, element, attribute)
    msg = str(e)
    assert str(p) in msg and f"line {line}" in msg and f"<{element}>" in msg
    assert repr(attribute) in msg and problem in msg


def test_broken_xml_names_line(tmp_path):
    p = tmp_path / "broken.xml"
    p.write_text('<routes>\n  <route id="0" town="urban:0">\n    <waypoints>\n  </route>\n'
                 '</routes>\n')
    with pytest.raises(RouteFileError, match=r"broken\.xml, line 4: broken XML: mismatched tag"):
        read_routes(p)


def test_towns():
    assert town_map("urban:3") == ("urban", 3, {})
    assert town_map("urban:3:blocks_x=4") == ("urban", 3, {"blocks_x": 4})
    with pytest.raises(ValueError) as ei:
        town_map("Town12", 0)
    assert str(ei.value) == ("route 0: town 'Town12' is not one of ours (urban, residential, "
                             "rural, highway; written as 'urban:SEED')")
    with pytest.raises(ValueError, match="seed"):
        town_map("urban:x")
    with pytest.raises(ValueError, match="unknown parameter 'nope'"):
        town_map("urban:1:nope=3")


def test_town12_reads_but_does_not_resolve(devtest):
    with pytest.raises(ValueError, match="route 1: town 'Town12' is not one of ours"):
        devtest[1].build_map()


def test_trigger_rule():
    n = 50
    pts = np.column_stack([np.arange(n, dtype=float), np.zeros(n)])
    dense = Route(pts, np.full(n, 4), np.zeros(n, int), pts[:, 0].copy(), np.zeros(n))
    mk = [ScenarioSpec("ok", "HardBreakRoute", (10.3, 1.9, 0.0, 9.0)),
          ScenarioSpec("far", "HardBreakRoute", (10.0, 2.1, 0.0, 0.0)),
          ScenarioSpec("turned", "HardBreakRoute", (10.0, 0.0, 0.0, 10.5)),
          ScenarioSpec("wrapped", "HardBreakRoute", (20.0, 0.5, 0.0, 355.0))]
    spec = RouteSpec("r", "urban:0", [(0.0, PRESETS["ClearNoon"])], np.zeros((2, 3)), mk)
    kept, dropped = scenarios_on_route(spec, dense)
    assert [k.scenario.name for k in kept] == ["ok", "wrapped"]
    assert kept[0].index == 10 and kept[1].index == 20
    assert math.isclose(kept[1].yaw_error_deg, 5.0)
    assert [d.scenario.name for d in dropped] == ["far", "turned"]
    assert "off the route" in dropped[0].reason


def test_inspect_devtest(capsys):
    assert main(["inspect", str(DEVTEST)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["num_routes"] == 2
    r0 = d["routes"][0]
    assert (r0["id"], r0["town"], r0["num_waypoints"], r0["num_scenarios"]) == \
        ("0", "Town12", 35, 68)
    assert [w["route_percentage"] for w in r0["weathers"]] == [0.0, 100.0]
    assert r0["weathers"][1]["time_of_day"] == "sunset"
    s = r0["scenarios"][1]
    assert s["type"] == "SignalizedJunctionLeftTurn"
    assert s["trigger_point"] == {"x": 571.1, "y": 5579.4, "z": 370.0, "yaw": 180.0}
    assert s["params"] == {"flow_speed": {"value": 16.6},
                           "source_dist_interval": {"from": 30, "to": 65}}


def test_inspect_error_exits_nonzero(tmp_path, capsys):
    p = tmp_path / "bad.xml"
    p.write_text(BAD["missing"][0])
    assert main(["inspect", str(p)]) == 1
    err = capsys.readouterr().err
    assert "line 5" in err and "<position>" in err and "'y'" in err
