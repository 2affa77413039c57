"""Tests for sim.signals and the signal queries of sim.map: phase timing, phase structure,
overrides, lane states and trigger volumes."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from sim.map import Map
from sim.maps import build_map
from sim.signals import Signals
from sim.types import JunctionControl, LaneKind, LightState

GREEN_S, YELLOW_S, ALL_RED_S = 7.0, 2.0, 1.5
DT = 0.05
G, Y, R = int(LightState.GREEN), int(LightState.YELLOW), int(LightState.RED)


@pytest.fixture(scope="module")
def town() -> Map:
    return build_map("urban", seed=0, blocks_x=4, blocks_y=4, green_s=GREEN_S,
                     yellow_s=YELLOW_S, all_red_s=ALL_RED_S)


@pytest.fixture(scope="module")
def states(town: Map) -> tuple[np.ndarray, np.ndarray]:
    """Times (T,) over two cycles and the light states (T, n_lights) at them."""
    cycle = max(c.cycle_s for c in town.controllers)
    t = np.arange(0.0, 2 * cycle, DT)
    sig = Signals(town)
    return t, np.stack([sig.state(float(x)).copy() for x in t])


def _runs(seq: np.ndarray) -> list[tuple[int, int]]:
    """Run-length encoding: [(value, length)]."""
    cut = np.flatnonzero(np.diff(seq)) + 1
    starts = np.concatenate([[0], cut])
    ends = np.concatenate([cut, [len(seq)]])
    return [(int(seq[a]), int(b - a)) for a, b in zip(starts, ends, strict=True)]


def _arm_heading(town: Map, light_id: int) -> float:
    light = town.lights[light_id]
    _xy, h = town.lanes.pose(np.array([light.lane_id]), np.array([light.stop_s]))
    return float(h[0])


def test_controllers_exist(town: Map) -> None:
    assert len(town.controllers) >= 2
    for c in town.controllers:
        assert (c.green_s, c.yellow_s, c.all_red_s) == (GREEN_S, YELLOW_S, ALL_RED_S)
        assert len(c.phases) == 2


def test_green_yellow_red_timing(town: Map, states: tuple[np.ndarray, np.ndarray]) -> None:
    """Each light cycles green (green_s) -> yellow (yellow_s) -> red (rest of the cycle)."""
    _t, st = states
    for c in town.controllers:
        red_s = c.cycle_s - GREEN_S - YELLOW_S
        for phase in c.phases:
            for lid in phase:
                runs = _runs(st[:, lid])[1:-1]  # drop the partial first and last runs
                assert len(runs) >= 4
                for (a, na), (b, _nb) in itertools.pairwise(runs):
                    assert (a, b) in ((G, Y), (Y, R), (R, G)), f"light {lid}: {a} -> {b}"
                    want = {G: GREEN_S, Y: YELLOW_S, R: red_s}[a]
                    assert abs(na * DT - want) <= DT + 1e-9, (lid, a, na * DT, want)


def test_all_red_then_next_phase(town: Map, states: tuple[np.ndarray, np.ndarray]) -> None:
    """After a phase's yellow every light of the controller is red for all_red_s, then the next
    phase turns green; at most one phase shows non-red at any time."""
    t, st = states
    for c in town.controllers:
        lead = [p[0] for p in c.phases]
        non_red = np.stack([st[:, lid] != R for lid in lead], axis=1)  # (T, P)
        assert (non_red.sum(axis=1) <= 1).all()
        for k, lid in enumerate(lead):
            nxt = lead[(k + 1) % len(lead)]
            ends = np.flatnonzero((st[:-1, lid] == Y) & (st[1:, lid] == R)) + 1
            for e in ends:
                starts = np.flatnonzero((st[e:-1, nxt] != G) & (st[e + 1:, nxt] == G))
                if len(starts) == 0:
                    continue
                gap_s = t[e + 1 + starts[0]] - t[e]
                assert abs(gap_s - ALL_RED_S) <= DT + 1e-9, (c.id, gap_s)
                assert (st[e: e + 1 + starts[0]][:, list(np.concatenate(c.phases))] == R).all()


def test_opposite_arms_share_phase_crossing_never_green_together(
        town: Map, states: tuple[np.ndarray, np.ndarray]) -> None:
    """On every signalized junction: lights of one phase face along one axis (opposite arms),
    and two lights on crossing arms are never green (or yellow) at the same time."""
    _t, st = states
    sig_j = {j.id for j in town.junctions if j.control == JunctionControl.SIGNALIZED}
    assert sig_j == {c.junction_id for c in town.controllers}
    for c in town.controllers:
        lights = np.concatenate(c.phases).astype(int)
        h = np.array([_arm_heading(town, lid) for lid in lights])
        parallel = np.abs(np.cos(h[:, None] - h[None])) > 0.9  # same or opposite direction
        for phase in c.phases:
            ph = np.array([_arm_heading(town, lid) for lid in phase])
            assert (np.abs(np.cos(ph[:, None] - ph[None])) > 0.9).all()
            # both directions of the axis are in the phase
            assert (np.cos(ph[:, None] - ph[None]) < -0.9).any()
        go = st[:, lights] != R  # (T, n)
        together = (go[:, :, None] & go[:, None, :]).any(axis=0)
        assert not (together & ~parallel).any(), f"crossing arms green together at {c.id}"
        assert go.any(axis=0).all(), "a light never turned green"


def test_force_overrides_and_releases(town: Map) -> None:
    sig = Signals(town)
    lid = town.controllers[0].phases[0][0]
    t = np.arange(0.0, town.controllers[0].cycle_s, 0.5)
    free = np.stack([sig.state(float(x)).copy() for x in t])
    assert (free[:, lid] == G).any()
    sig.state(float(t[0]))  # fill the cache, force must invalidate it
    sig.force([lid], LightState.RED)
    forced = np.stack([sig.state(float(x)).copy() for x in t])
    assert (forced[:, lid] == R).all()
    others = np.arange(len(town.lights)) != lid
    assert (forced[:, others] == free[:, others]).all()
    sig.force([lid], LightState.GREEN)
    assert sig.state(float(t[0]))[lid] == G
    sig.force([lid], -1)
    again = np.stack([sig.state(float(x)).copy() for x in t])
    assert (again == free).all()


def test_lane_state_maps_lanes_to_lights(town: Map) -> None:
    sig = Signals(town)
    lt = town.lanes
    for x in (0.0, 3.3, 11.0, 17.5):
        st = sig.state(x)
        ls = sig.lane_state(st)
        assert ls.shape == (len(lt),)
        has = lt.light >= 0
        assert (ls[has] == st[lt.light[has]]).all()
        assert (ls[~has] == int(LightState.NONE)).all()
    for light in town.lights:
        assert lt.light[light.lane_id] == light.id
    # a bike lane at a signalized entry shares the head of the driving lane beside it
    bikes = np.flatnonzero((lt.kind == LaneKind.BIKE) & (lt.light >= 0))
    for b in bikes:
        assert town.lights[lt.light[b]].lane_id in town.roads[lt.road[b]].groups[0] + (
            town.roads[lt.road[b]].groups[-1])


def _point_on(town: Map, lane: int, s: float) -> np.ndarray:
    xy, _h = town.lanes.pose(np.array([lane]), np.array([s]))
    return xy[0]


def test_lights_affecting_trigger_volume(town: Map) -> None:
    for light in town.lights:
        lane = light.lane_id
        near = _point_on(town, lane, light.stop_s - 1.0)
        far = _point_on(town, lane, max(light.stop_s - 40.0, 0.0))
        assert town.lights_affecting(lane, near) == [light]
        assert town.lights_affecting(lane, far) == []
        assert light in town.lights_affecting(lane)
    plain = next(i for i in range(len(town.lanes)) if town.lanes.light[i] < 0)
    assert town.lights_affecting(plain) == []


def test_stop_signs_affecting_trigger_volume(town: Map) -> None:
    assert len(town.stop_signs) > 0
    for sign in town.stop_signs:
        lane = sign.lane_id
        near = _point_on(town, lane, sign.stop_s - 1.0)
        far = _point_on(town, lane, max(sign.stop_s - 40.0, 0.0))
        assert town.stop_signs_affecting(lane, near) == [sign]
        assert town.stop_signs_affecting(lane, far) == []
        assert town.lanes.stop_sign[lane] == sign.id
