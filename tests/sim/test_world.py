"""Tests for sim.world: bit-for-bit determinism per (config, seed), the actor table's ids and
rows, the fixed step."""

from __future__ import annotations

import numpy as np
import pytest

from sim.actors import ActorTable
from sim.config import DT, WorldConfig
from sim.ego import EgoState, ego_step
from sim.follower import RouteFollower
from sim.route import random_route
from sim.types import ActorKind, Controller
from sim.world import World

CONFIGS = {
    "urban": WorldConfig(map="urban", vehicles_count=25, pedestrians_count=20),
    "highway": WorldConfig(map="highway", vehicles_count=25, pedestrians_count=0),
}


def _episode(cfg: WorldConfig, seed: int, steps: int = 300) -> tuple[str, World, float]:
    """Drive a fresh world (episode seed `seed`, one fixed route) with a RouteFollower for
    `steps`: the final actor-table digest, the world and the route progress (m)."""
    world = World(cfg)
    route = random_route(world.map, np.random.default_rng(0), 300.0)
    world.reset(seed, route.points[0], float(route.heading[0]))
    driver = RouteFollower(route)
    for _ in range(steps):
        world.step(*driver.drive(world))
    return world.actors().digest(), world, driver.progress_m()


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_same_seed_same_world(name: str) -> None:
    """Same config and seed: identical digests after 300 steps; another episode seed (same
    route, same ego start) differs."""
    cfg = CONFIGS[name]
    a, wa, progress = _episode(cfg, 7)
    b, _, _ = _episode(cfg, 7)
    c, _, _ = _episode(cfg, 8)
    assert a == b
    assert a != c
    assert progress > 20.0  # the follower actually drove
    assert len(wa.traffic) > 0
    if name == "urban":
        assert len(wa.walkers) > 0


def test_reset_reuses_world_deterministically() -> None:
    """Resetting the same World object with a seed replays the same episode as a fresh one."""
    cfg = CONFIGS["urban"]
    world = World(cfg)
    route = random_route(world.map, np.random.default_rng(3), 200.0)
    digests = []
    for _ in range(2):
        world.reset(3, route.points[0], float(route.heading[0]))
        for _ in range(100):
            world.step(0.4, 0.0, 0.0)
        digests.append(world.actors().digest())
    assert digests[0] == digests[1]


def _check_table(tab: ActorTable) -> None:
    n = len(tab)
    assert n > 1
    assert len(np.unique(tab.id)) == n
    assert tab.id[0] == 0 and tab.row(0) == 0
    assert tab.controller[0] == Controller.EGO and tab.kind[0] == ActorKind.VEHICLE
    assert (tab.id[1:] > 0).all()
    assert (tab.controller[1:] != Controller.EGO).all()
    for k in ActorTable.__dataclass_fields__:
        assert len(getattr(tab, k)) == n, k
    assert tab.xy.shape == (n, 2) and np.isfinite(tab.xy).all()


def test_actor_table_ids_unique_ego_first() -> None:
    """Unique ids, ego id 0 in row 0, also with scripted actors and after upkeep passes."""
    world = World(CONFIGS["urban"])
    route = random_route(world.map, np.random.default_rng(1), 200.0)
    world.reset(1, route.points[0], float(route.heading[0]))
    _check_table(world.actors())
    sid = world.scripted.add(ActorKind.BICYCLE, route.points[20], route.points[40], 3.0, 0.0)
    wid = world.walkers.script_crossing(route.points[30], route.points[35], 1.0)
    for _ in range(60):
        world.step(0.3, 0.0, 0.0)
    tab = world.actors()
    _check_table(tab)
    assert tab.kind[tab.row(sid)] == ActorKind.BICYCLE
    assert tab.kind[tab.row(wid)] == ActorKind.PEDESTRIAN


def test_actor_table_follows_adds_and_removes_between_steps() -> None:
    """The cached table is rebuilt when a scenario adds or removes actors between two steps
    (the expert reads it after the scenarios' update)."""
    world = World(CONFIGS["urban"])
    route = random_route(world.map, np.random.default_rng(1), 200.0)
    world.reset(1, route.points[0], float(route.heading[0]))
    world.step(0.0, 0.0, 0.0)
    before = world.actors()
    sid = world.scripted.add(ActorKind.BICYCLE, route.points[20], route.points[21], 0.0, 0.0)
    assert sid in world.actors().id and sid not in before.id
    world.scripted.remove([sid])
    gone = int(world.traffic.id[0])
    world.traffic.remove(np.array([gone]))
    wid = int(world.walkers.id[0])
    world.walkers.remove([wid])
    ids = world.actors().id
    assert sid not in ids and gone not in ids and wid not in ids
    assert world.actors() is world.actors()  # unchanged actors: the cached table


def test_fixed_step() -> None:
    """The world steps at a fixed 1/20 s: t == steps * 0.05."""
    assert DT == 0.05
    world = World(WorldConfig(map="urban", vehicles_count=0, pedestrians_count=0))
    route = random_route(world.map, np.random.default_rng(0), 100.0)
    world.reset(0, route.points[0], float(route.heading[0]))
    assert world.dt == 0.05 and world.t == 0.0
    ref = EgoState(float(route.points[0][0]), float(route.points[0][1]),
                   float(route.heading[0]))
    for _ in range(40):
        world.step(1.0, 0.2, 0.0)
        ref = ego_step(world.config.ego, ref, 1.0, 0.2, 0.0, 0.05)
    assert world.ego == ref
    assert world.steps == 40
    assert world.t == pytest.approx(2.0)


@pytest.mark.parametrize("kind", [ActorKind.PEDESTRIAN, ActorKind.BICYCLE])
def test_script_crossing_anywhere(kind: ActorKind) -> None:
    """A scenario makes a pedestrian or cyclist cross anywhere at a given speed after a delay."""
    w = World(WorldConfig(vehicles_count=0, pedestrians_count=0))
    w.reset(0, w.map.bounds[0] - 50.0, 0.0)
    start, end = np.array([40.0, 10.0]), np.array([40.0, 30.0])
    aid = w.script_crossing(kind, start, end, speed_mps=2.0, delay_s=1.0)
    for _ in range(20):  # 1 s: still waiting
        w.step(0.0, 0.0, 1.0)
    a = w.actors()
    r = a.row(aid)
    assert a.kind[r] == kind
    assert np.allclose(a.xy[r], start, atol=0.15)
    for _ in range(100):  # 5 s at 2 m/s: 10 m along
        w.step(0.0, 0.0, 1.0)
    a = w.actors()
    r = a.row(aid)
    assert abs(a.xy[r, 1] - 20.0) < 0.3 and abs(a.xy[r, 0] - 40.0) < 1e-6
    for _ in range(120):  # arrives and stays
        w.step(0.0, 0.0, 1.0)
    a = w.actors()
    assert np.allclose(a.xy[a.row(aid)], end, atol=1e-6)


def test_scripted_add_without_a_size_for_its_kind_is_refused_whole() -> None:
    """A kind with no default size needs `size=`: refused before any column changes."""
    world = World(CONFIGS["urban"])
    route = random_route(world.map, np.random.default_rng(1), 200.0)
    world.reset(1, route.points[0], float(route.heading[0]))
    before = len(world.scripted.id)
    with pytest.raises(ValueError, match="STATIC has no default size"):
        world.scripted.add(ActorKind.STATIC, route.points[20], route.points[21], 0.0, 0.0)
    assert len(world.scripted.id) == len(world.scripted.size) == before
    world.step(0.0, 0.0, 0.0)  # the world still steps


def test_a_non_finite_control_raises_before_the_world_changes() -> None:
    w = World(CONFIGS["urban"])
    route = random_route(w.map, np.random.default_rng(3), 200.0)
    w.reset(0, route.points[0], float(route.heading[0]))
    w.step(0.3, 0.0, 0.0)
    t, ego = w.t, w.ego
    with pytest.raises(ValueError, match=r"control .* must be finite"):
        w.step(0.3, float("inf"), 0.0)
    assert (w.t, w.ego) == (t, ego)
