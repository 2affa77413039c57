"""The route corridor: background vehicles of a route run live along the route only."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sim.config import WorldConfig
from sim.corridor import CorridorConfig, RouteCorridor
from sim.ego import EgoState
from sim.follower import RouteFollower
from sim.route import Route, random_route
from sim.world import MAINTAIN_EVERY, World


def _world(map_name: str = "urban", corridor: CorridorConfig | None = None,
           vehicles: int = 30) -> tuple[World, Route]:
    w = World(WorldConfig(map=map_name, vehicles_count=vehicles, pedestrians_count=0,
                          corridor=corridor or CorridorConfig()))
    route = random_route(w.map, np.random.default_rng(3), 500.0)
    return w, route


def _reset(w: World, route: Route, seed: int = 0, with_route: bool = True) -> None:
    w.reset(seed, route.points[0], float(route.heading[0]), route=route if with_route else None)


def _in_corridor(w: World, margin_m: float) -> np.ndarray:
    """(T,) whether each background vehicle lies in the corridor window around the ego."""
    c = w.corridor
    assert c is not None
    return c.inside(w.traffic.lane, w.traffic.s, c.locate(w.ego.xy), w.ego.speed, margin_m)


def test_corridor_holds_the_route_and_not_far_roads() -> None:
    w, route = _world()
    c = RouteCorridor(w.map, route)
    lt = w.map.lanes
    on_route = lt.start[route.lanes] + np.minimum(
        (route.s * lt.inv_spacing[route.lanes]).astype(np.int64), lt.count[route.lanes] - 1)
    assert c.member[on_route].all()
    # lane points further than 60 m from every route point belong to no part of the corridor
    d = np.abs(lt.points_z[:, None] - c.route_z[None, :]).min(axis=1)
    assert (d > 60.0).any()
    far_roads = ~np.isin(lt.road, lt.road[route.lanes])
    assert not c.member[(d > 60.0) & far_roads[np.repeat(np.arange(len(lt)), lt.count)]].any()


@pytest.mark.parametrize("map_name", ["urban", "highway"])
def test_background_vehicles_stay_in_the_corridor(map_name: str) -> None:
    w, route = _world(map_name)
    _reset(w, route)
    assert len(w.traffic) > 0
    assert _in_corridor(w, 0.0).all()  # spawned in the window itself
    follower = RouteFollower(route)
    margin = w.config.corridor.despawn_margin_m
    for _ in range(30 * MAINTAIN_EVERY):
        w.step(*follower.drive(w))
        if w.steps % MAINTAIN_EVERY == 0:  # right after a spawn / despawn pass
            assert _in_corridor(w, margin).all()


def test_vehicles_left_behind_are_replaced_ahead() -> None:
    w, route = _world()
    _reset(w, route)
    before = set(w.traffic.id.tolist())
    assert before
    # the ego jumps 300 m on along its route: everyone is now far behind it
    k = int(np.searchsorted(w.corridor.route_u, 300.0))
    w.ego = EgoState(float(route.points[k, 0]), float(route.points[k, 1]),
                     float(route.heading[k]), 0.0)
    w.corridor.k = k
    for _ in range(MAINTAIN_EVERY):
        w.step(0.0, 0.0, 1.0)
    assert len(w.traffic) > 0
    assert not before & set(w.traffic.id.tolist())
    assert _in_corridor(w, 0.0).all()


def test_same_seed_same_run_and_disabled_is_the_radius_pool() -> None:
    w, route = _world()
    digests = []
    for _ in range(2):
        _reset(w, route, seed=5)
        follower = RouteFollower(route)
        for _ in range(3 * MAINTAIN_EVERY):
            w.step(*follower.drive(w))
        digests.append(w.actors().digest())
    assert digests[0] == digests[1]
    # disabled (or no route): the pool anywhere within the radius, as before the corridor
    off, _ = _world(corridor=dataclasses.replace(CorridorConfig(), enabled=False))
    runs = []
    for world, with_route in ((off, True), (w, False)):
        _reset(world, route, seed=5, with_route=with_route)
        assert world.corridor is None
        follower = RouteFollower(route)
        for _ in range(3 * MAINTAIN_EVERY):
            world.step(*follower.drive(world))
        runs.append(world.actors().digest())
    assert runs[0] == runs[1] != digests[0]


def test_pool_size_follows_the_window_length() -> None:
    w, route = _world(vehicles=1000)
    _reset(w, route)
    spots, count = w._corridor_spots()
    assert spots is not None
    lane_m = w.map.lanes.spacing[w.traffic.spawn_lane[spots]].sum()
    assert count == int(np.ceil(lane_m / w.config.corridor.lane_m_per_vehicle)) < 1000
    assert len(w.traffic) <= count


def test_route_junctions_bring_their_entries_until_quieted() -> None:
    w, route = _world()
    _reset(w, route)
    c = w.corridor
    assert c is not None and c.junction_points
    lt = w.map.lanes
    lane_of = np.repeat(np.arange(len(lt)), lt.count)

    def side_entries(jid: int) -> np.ndarray:
        return np.isin(lane_of[c.junction_points[jid]], w.map.junctions[jid].entries)

    # the ends of side entries belong to the corridor
    jid = next(j for j in c.junction_points if side_entries(j).any())
    pts, side = c.junction_points[jid], side_entries(jid)
    # its side entries reach `junction_entry_m` back from the stop line, no further
    s_end = lt.length[lane_of[pts[side]]] - (pts[side] - lt.start[lane_of[pts[side]]]) * (
        lt.spacing[lane_of[pts[side]]])
    assert s_end.max() <= w.config.corridor.junction_entry_m + 1.0
    # a standing vehicle on a side connector of that junction, the ego 15 m before it: kept
    # by the upkeep until the junction is quiet, then cleared
    k = int(np.argmax(lt.junction[route.lanes] == jid))
    k = int(np.searchsorted(c.route_u, c.route_u[k] - 15.0))
    w.ego = EgoState(float(route.points[k, 0]), float(route.points[k, 1]),
                     float(route.heading[k]), 0.0)
    c.k = k
    conn = next(int(x) for x in w.map.junctions[jid].connectors if x not in route.lanes)
    aid = w.traffic.place([conn], 1.0, 0.0, role=0)
    for _ in range(MAINTAIN_EVERY):
        w.step(0.0, 0.0, 1.0)
    assert aid in w.traffic.id
    w.quiet_junction(jid)
    assert not c.member[pts].any()
    for _ in range(MAINTAIN_EVERY):
        w.step(0.0, 0.0, 1.0)
    assert aid not in w.traffic.id
