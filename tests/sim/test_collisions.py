"""Tests for sim.collisions through the world: kinds and ids of events with props, traffic,
pedestrians and bicycles; each contact reported once when it starts; quiet clear scenes."""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pytest

from sim.collisions import CollisionEvent, static_id
from sim.config import WorldConfig
from sim.ego import EgoState
from sim.map import PropKind
from sim.route import random_route
from sim.types import ActorKind
from sim.world import World


@pytest.fixture(scope="module")
def urban() -> World:
    """An empty urban world (no background actors); each test resets it."""
    return World(WorldConfig(map="urban", vehicles_count=0, pedestrians_count=0))


def _ego_events(events: list[CollisionEvent]) -> list[CollisionEvent]:
    return [e for e in events if 0 in (e.id_a, e.id_b)]


def _other(e: CollisionEvent) -> tuple[int, ActorKind]:
    """(id, kind) of the ego's partner in an ego event."""
    return (e.id_b, e.kind_b) if e.id_a == 0 else (e.id_a, e.kind_a)


def _drive(world: World, steps: int, throttle: float = 1.0) -> list[CollisionEvent]:
    out: list[CollisionEvent] = []
    for _ in range(steps):
        out += world.step(throttle, 0.0, 0.0)
    return out


_ALL = pymunk.ShapeFilter()


def _approach(world: World, prop: int, dist_m: float = 9.0) -> tuple[np.ndarray, float]:
    """A start pose `dist_m` from prop `prop`'s centre facing it, whose straight path (2.4 m
    wide) touches no other prop."""
    props = world.map.props
    c = props.center[prop]
    space = world.collisions.space
    for k in range(16):
        a = k * math.pi / 8
        start = c - dist_m * np.array([math.cos(a), math.sin(a)])
        back = start - 3.0 * np.array([math.cos(a), math.sin(a)])
        hits = space.segment_query(tuple(back), tuple(c), 1.2, _ALL)
        if {h.shape.prop_index for h in hits} == {prop}:
            return start, a
    raise LookupError(f"no clear approach to prop {prop}")


def _reachable_prop(world: World, kind: int) -> tuple[int, np.ndarray, float]:
    """The first prop of `kind` with a clear approach: (index, start xy, heading)."""
    props = world.map.props
    for prop in np.flatnonzero(props.kind == kind)[:30].tolist():
        try:
            return (prop, *_approach(world, prop))
        except LookupError:
            continue
    pytest.fail(f"no prop of kind {kind} with a clear approach")


@pytest.mark.parametrize("kind, expect", [(PropKind.PARKED_CAR, ActorKind.VEHICLE),
                                          (PropKind.BUILDING, ActorKind.STATIC),
                                          (PropKind.TREE, ActorKind.STATIC),
                                          (PropKind.POLE, ActorKind.STATIC)])
def test_ego_into_prop(urban: World, kind: int, expect: ActorKind) -> None:
    """Full throttle straight at a prop: one event with id -1 - prop index and the prop's kind."""
    prop, start, heading = _reachable_prop(urban, kind)
    urban.reset(0, start, heading)
    assert urban.events == []
    events = _ego_events(_drive(urban, 60))
    assert events, "no collision"
    first = events[0]
    assert first.id_a == 0 and first.kind_a == ActorKind.VEHICLE
    assert first.id_b == static_id(prop) == -1 - prop
    assert first.kind_b == expect
    assert first.speed_a_mps > 0 and first.speed_b_mps == 0.0
    assert sum(e.id_b == first.id_b for e in events) == 1  # reported once while pushing on


def test_scripted_bicycle_into_building(urban: World) -> None:
    """Scripted actors are free movers: they hit static props too (BICYCLE vs STATIC)."""
    prop, start, heading = _reachable_prop(urban, PropKind.BUILDING)
    lat = np.array([-math.sin(heading), math.cos(heading)])
    urban.reset(0, start + 30.0 * lat, heading)  # the ego well away
    bid = urban.scripted.add(ActorKind.BICYCLE, start, urban.map.props.center[prop], 5.0, 0.0)
    events = _drive(urban, 60, throttle=0.0)
    assert len(events) == 1, events
    e = events[0]
    assert (e.id_a, e.kind_a, e.id_b, e.kind_b) == (bid, ActorKind.BICYCLE, static_id(prop),
                                                    ActorKind.STATIC)


def _lane_point(world: World, seed: int = 3) -> tuple[np.ndarray, float]:
    route = random_route(world.map, np.random.default_rng(seed), 60.0)
    return route.points[0], float(route.heading[0])


def test_ego_into_traffic_vehicle() -> None:
    """The ego driven head-on into a traffic vehicle: kind VEHICLE on both sides, both ids."""
    world = World(WorldConfig(map="urban", vehicles_count=8, pedestrians_count=0))
    xy, h = _lane_point(world)
    world.reset(1, xy, h)
    tab = world.actors()
    r = 1
    vid = int(tab.id[r])
    vh = float(tab.heading[r])
    fwd = np.array([math.cos(vh), math.sin(vh)])
    start = tab.xy[r] + 9.0 * fwd
    world.ego = EgoState(float(start[0]), float(start[1]), vh + math.pi, 10.0)
    events = _ego_events(_drive(world, 40))
    assert events, "no collision"
    hit = [e for e in events if _other(e)[0] == vid]
    assert len(hit) == 1, events
    e = hit[0]
    assert {e.id_a, e.id_b} == {0, vid}
    assert e.kind_a == ActorKind.VEHICLE and e.kind_b == ActorKind.VEHICLE


def test_pedestrian_walks_into_standing_ego(urban: World) -> None:
    """A scripted pedestrian crossing in front of the standing ego: one PEDESTRIAN event."""
    xy, h = _lane_point(urban)
    urban.reset(0, xy, h)
    lat = np.array([-math.sin(h), math.cos(h)])
    fwd = np.array([math.cos(h), math.sin(h)])
    p = xy + 1.0 * fwd
    pid = urban.walkers.script_crossing(p + 4.0 * lat, p - 4.0 * lat, 1.5, delay_s=0.5)
    events = _ego_events(_drive(urban, 120, throttle=0.0))
    assert len(events) == 1, events
    assert _other(events[0]) == (pid, ActorKind.PEDESTRIAN)
    assert urban.ego.speed == 0.0


def test_ego_drives_into_pedestrian(urban: World) -> None:
    """The ego driving into a pedestrian standing on its lane: PEDESTRIAN, reported once."""
    xy, h = _lane_point(urban)
    urban.reset(0, xy, h)
    fwd = np.array([math.cos(h), math.sin(h)])
    p = xy + 12.0 * fwd
    pid = urban.walkers.script_crossing(p, p, 0.0, delay_s=1000.0)
    events = _ego_events(_drive(urban, 80, throttle=0.6))
    assert [_other(e) for e in events] == [(pid, ActorKind.PEDESTRIAN)]


def test_scripted_bicycle_into_ego(urban: World) -> None:
    """A scripted bicycle riding into the standing ego and stopping on it: BICYCLE, once."""
    xy, h = _lane_point(urban)
    urban.reset(0, xy, h)
    lat = np.array([-math.sin(h), math.cos(h)])
    bid = urban.scripted.add(ActorKind.BICYCLE, xy + 8.0 * lat, xy, 4.0, 0.2)
    events = _ego_events(_drive(urban, 100, throttle=0.0))
    assert len(events) == 1, events
    assert _other(events[0]) == (bid, ActorKind.BICYCLE)
    e = events[0]
    assert (e.speed_a_mps if e.id_a == bid else e.speed_b_mps) > 0.0


def test_contact_restarts_give_new_event(urban: World) -> None:
    """A pedestrian walking through the ego and out, then back: two separate events."""
    xy, h = _lane_point(urban)
    urban.reset(0, xy, h)
    lat = np.array([-math.sin(h), math.cos(h)])
    urban.walkers.script_crossing(xy + 4.0 * lat, xy - 4.0 * lat, 2.0)
    urban.walkers.script_crossing(xy - 5.0 * lat, xy + 5.0 * lat, 2.0, delay_s=6.0)
    events = _ego_events(_drive(urban, 240, throttle=0.0))
    assert len(events) == 2, events
    assert events[1].t_s - events[0].t_s > 3.0


def test_no_events_in_clear_scene(urban: World) -> None:
    """The ego standing on a lane in an empty world, then crawling: no events."""
    xy, h = _lane_point(urban)
    urban.reset(0, xy, h)
    assert urban.events == []
    assert _drive(urban, 100, throttle=0.0) == []


def test_clearance_map_covers_overlapping_props(urban: World) -> None:
    """No point inside a prop counts as clear of props, also where props overlap (the
    clearance map must rasterise the union of the props)."""
    det, props = urban.collisions, urban.map.props
    inside_clear = [k for k in range(len(props)) if det.clear_of_props(props.center[k], 0.1)]
    assert inside_clear == [], f"{len(inside_clear)} prop centres count as clear"


def test_ego_inside_overlapping_buildings_collides(urban: World) -> None:
    """The ego placed at a building's centre where two buildings overlap touches them."""
    det, props = urban.collisions, urban.map.props
    for k in np.flatnonzero(props.kind == PropKind.BUILDING).tolist():
        under = det.space.point_query(tuple(map(float, props.center[k])), 0.0, _ALL)
        if len(under) > 1:
            break
    else:
        pytest.skip("no overlapping buildings on this map")
    urban.reset(0, props.center[k], 0.0)
    assert static_id(k) in {e.id_b for e in urban.events}, urban.events
