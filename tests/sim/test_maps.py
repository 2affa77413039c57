"""Map builders: determinism, lane connectivity, speed limits, signals and props."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from sim.map import Map, PropKind
from sim.maps import build_map
from sim.types import JunctionControl, LaneKind

MAPS = ("urban", "residential", "rural", "highway")
KMH = 1 / 3.6


@functools.cache
def built(name: str, seed: int = 0) -> Map:
    return build_map(name, seed=seed)


def _driving(m: Map) -> np.ndarray:
    return np.flatnonzero(m.lanes.kind == LaneKind.DRIVING)


@pytest.mark.parametrize("name", MAPS)
def test_builds_with_defaults(name):
    m = built(name)
    assert m.name == name
    assert len(m.lanes) > 0 and len(m.roads) > 0
    assert np.all(m.bounds[0] < m.bounds[1])


@pytest.mark.parametrize("name", MAPS)
def test_same_seed_same_map(name):
    a, b = built(name), build_map(name, seed=0)
    assert np.array_equal(a.lanes.points, b.lanes.points)
    assert np.array_equal(a.lanes.successors, b.lanes.successors)
    assert np.array_equal(a.props.kind, b.props.kind)
    assert np.array_equal(a.props.center, b.props.center)
    assert np.array_equal(a.props.size, b.props.size)


@pytest.mark.parametrize("name", MAPS)
def test_different_seed_differs(name):
    a, b = built(name, 0), built(name, 1)
    same_lanes = a.lanes.points.shape == b.lanes.points.shape and np.array_equal(
        a.lanes.points, b.lanes.points)
    same_props = a.props.center.shape == b.props.center.shape and np.array_equal(
        a.props.center, b.props.center)
    assert not (same_lanes and same_props)
    if name in ("urban", "residential"):
        assert not same_props


@pytest.mark.parametrize("name", MAPS)
def test_connected_lanes_meet(name):
    m = built(name)
    lt = m.lanes
    for lane in range(len(lt)):
        end = lt.polyline(lane)[-1]
        for nxt in lt.successors[lane][lt.successors[lane] >= 0]:
            gap = float(np.linalg.norm(lt.polyline(int(nxt))[0] - end))
            assert gap < 0.5, (name, lane, int(nxt), gap)
            assert lane in lt.predecessors[nxt]


@pytest.mark.parametrize("name", ("urban", "residential"))
def test_closed_networks_have_no_dead_ends(name):
    m = built(name)
    lt = m.lanes
    for lane in _driving(m):
        assert lt.successors[lane, 0] >= 0, (name, lane)
        assert lt.predecessors[lane, 0] >= 0, (name, lane)


@pytest.mark.parametrize("name", ("rural", "highway"))
def test_dead_ends_are_few(name):
    m = built(name)
    lt = m.lanes
    dead = [lane for lane in _driving(m) if lt.successors[lane, 0] < 0]
    assert 0 < len(dead) < len(_driving(m)) / 2


def test_speed_limits():
    res = built("residential")
    assert np.allclose(res.lanes.speed_limit[_driving(res)], 30 * KMH)
    rural = built("rural")
    v = rural.lanes.speed_limit[_driving(rural)]
    assert np.all((v >= 50 * KMH - 1e-9) & (v <= 90 * KMH + 1e-9))
    assert np.isclose(v.max(), 80 * KMH)
    hw = built("highway")
    main = [r for r in hw.roads if r.name.startswith(("east", "west"))]
    assert main
    for r in main:
        assert 90 * KMH - 1e-9 <= r.speed_limit_mps <= 120 * KMH + 1e-9
    fast = build_map("highway", speed_kmh=120.0)
    assert np.isclose(fast.lanes.speed_limit.max(), 120 * KMH)


def test_urban_features():
    m = built("urban")
    four = [j for j in m.junctions if len(_arms(m, j)) == 4]
    controls = {j.control for j in four}
    assert JunctionControl.SIGNALIZED in controls
    assert JunctionControl.ALL_WAY_STOP in controls
    t_junctions = [j for j in m.junctions if len(_arms(m, j)) == 3]
    assert t_junctions and all(j.control == JunctionControl.PRIORITY for j in t_junctions)
    assert len(m.lights) > 0 and len(m.controllers) > 0
    assert np.any(m.lanes.kind == LaneKind.PARKING)
    assert np.any(m.lanes.kind == LaneKind.BIKE)


def test_residential_features():
    m = built("residential")
    assert len(m.stop_signs) > 0
    controls = {j.control for j in m.junctions}
    assert JunctionControl.ALL_WAY_STOP in controls
    assert JunctionControl.PRIORITY in controls
    assert np.any(m.lanes.kind == LaneKind.PARKING)
    assert np.any(m.props.kind == PropKind.PARKED_CAR)
    assert np.any(m.props.kind == PropKind.BUILDING)
    assert np.any(m.props.kind == PropKind.TREE)
    # one driving lane per direction everywhere
    for r in m.roads:
        for g in r.groups:
            assert sum(m.lanes.kind[i] == LaneKind.DRIVING for i in g) == 1
    # priority junctions: stop signs only on the stem (one entry of three)
    for j in m.junctions:
        if j.control == JunctionControl.PRIORITY:
            signed = [e for e in j.entries if m.lanes.stop_sign[e] >= 0]
            assert len(signed) == 1


def test_rural_side_road_junctions():
    m = built("rural")
    assert len(m.junctions) >= 2
    for j in m.junctions:
        assert j.control == JunctionControl.PRIORITY
        assert len(_arms(m, j)) == 3
        signed = [e for e in j.entries if m.lanes.stop_sign[e] >= 0]
        assert len(signed) == 1
        # the signed entry belongs to a side road
        assert m.roads[m.lanes.road[signed[0]]].name.startswith("side")
    assert len(m.crosswalks) == 0 and len(m.sidewalks) == 0


def test_highway_lanes_and_ramps():
    m = built("highway")
    lt = m.lanes
    for r in m.roads:
        if r.name.startswith(("east", "west")):
            assert len(r.groups) == 1 and len(r.groups[0]) >= 3
    # on-ramp: an acceleration lane with no successor beside a lane that carries on
    accel = [i for i in range(len(lt)) if lt.successors[i, 0] < 0 and lt.left[i] >= 0
             and lt.successors[lt.left[i], 0] >= 0]
    assert len(accel) >= 2  # one per direction
    for i in accel:
        assert lt.predecessors[i, 0] >= 0  # fed by the ramp
        assert lt.right[lt.left[i]] == i
    # off-ramp: a kerb lane with two successors
    split = [i for i in range(len(lt)) if (lt.successors[i] >= 0).sum() == 2]
    assert len(split) >= 2
    assert len(m.junctions) == 0 and len(m.crosswalks) == 0
    # highway-env's graph sees the chain: on-ramp -> mainline -> off-ramp
    ramps = {r.name: r.groups[0][0] for r in m.roads if r.name.startswith("ramp_")}
    idx = lt.network_index
    path = m.network.shortest_path(idx[ramps["ramp_on_east"]][0], idx[ramps["ramp_off_east"]][1])
    assert len(path) >= 4
    five = build_map("highway", lanes=5)
    assert max(len(r.groups[0]) for r in five.roads) == 6


@pytest.mark.parametrize("name", MAPS)
def test_props(name):
    m = built(name)
    kinds = set(m.props.kind.tolist())
    assert kinds & {PropKind.BUILDING, PropKind.TREE, PropKind.POLE}


@pytest.mark.parametrize("name", MAPS)
def test_props_off_driving_lanes(name):
    m = built(name)
    for k in np.flatnonzero(m.props.kind != PropKind.PARKED_CAR):
        lane, _s, d = m.project(m.props.center[k], max_dist_m=3.0)
        assert lane < 0 or abs(d) > m.lanes.width[lane] / 2, (name, k)


@pytest.mark.parametrize("name, key, value", [
    ("urban", "blocks_x", 1), ("residential", "blocks_x", 9), ("residential", "block_m", 20.0),
    ("rural", "speed_kmh", 120.0), ("rural", "length_m", 100.0), ("highway", "lanes", 2),
    ("highway", "speed_kmh", 60.0),
])
def test_bad_params_raise(name, key, value):
    with pytest.raises(ValueError) as err:
        build_map(name, **{key: value})
    assert key in str(err.value) and repr(value) in str(err.value)


@pytest.mark.parametrize("name", MAPS)
def test_unknown_param_raises(name):
    with pytest.raises(ValueError, match="no_such_key"):
        build_map(name, no_such_key=1)


def _arms(m: Map, junction) -> set[int]:
    """Road ids whose lanes enter or leave the junction."""
    lt = m.lanes
    roads = set()
    for c in junction.connectors:
        for x in (*lt.predecessors[c], *lt.successors[c]):
            if x >= 0:
                roads.add(int(lt.road[x]))
    return roads
