"""Tests for sim.walkers: placement, crossing rules, scripted crossings, determinism, upkeep."""

from __future__ import annotations

import numpy as np
import pytest

from sim.actors import IdSource
from sim.maps import build_map
from sim.types import ActorKind, Controller, LightState
from sim.walkers import CROSS, SCRIPT, WAIT, WalkerConfig, Walkers

DT = 0.05
NO_XY = np.zeros((0, 2))
NO_V = np.zeros(0)


@pytest.fixture(scope="module")
def world():
    return build_map("urban", seed=0)


def _walkers(m, seed=0, **cfg) -> Walkers:
    return Walkers(m, np.random.default_rng(seed), IdSource(), WalkerConfig(**cfg))


def _lights(m, state: LightState) -> np.ndarray:
    return np.full(len(m.lights), int(state), np.int64)


def _in_polys(xy: np.ndarray, polys: np.ndarray) -> np.ndarray:
    """Points (N, 2) inside any of the convex quads (P, 4, 2): (N,) bool."""
    a = polys[None]  # (1, P, 4, 2)
    b = np.roll(polys, -1, axis=1)[None]
    p = xy[:, None, None]  # (N, 1, 1, 2)
    cr = (b[..., 0] - a[..., 0]) * (p[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (
        p[..., 0] - a[..., 0])  # (N, P, 4)
    return ((cr >= 0).all(-1) | (cr <= 0).all(-1)).any(-1)


def _signalized(m) -> list[int]:
    return [c.id for c in m.crosswalks if any(m.lanes.light[int(r[0])] >= 0 for r in c.lanes)]


def _dist_to_sidewalk_edges(m, xy: np.ndarray) -> np.ndarray:
    g = m.walk_graph
    e = g.edges[g.edge_crosswalk < 0]
    a, b = g.nodes[e[:, 0]][None], g.nodes[e[:, 1]][None]
    p = xy[:, None]
    ab = b - a
    t = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0, 1)
    return np.linalg.norm(a + ab * t[..., None] - p, axis=-1).min(axis=1)


def test_spawn_on_sidewalks(world):
    w = _walkers(world)
    ids = w.spawn(200)
    assert len(ids) == 200 and len(np.unique(ids)) == 200
    assert (_dist_to_sidewalk_edges(world, w.xy) < 1.5).all()
    assert (w.crosswalk == -1).all()
    lo, hi = WalkerConfig().speed_range_mps
    assert ((w.pref_speed >= lo) & (w.pref_speed <= hi)).all()
    c = world.crosswalks[3].polygon.mean(axis=0)
    w.spawn(50, near_xy=c, radius_m=15.0)
    near = w.xy[-50:]
    assert (np.linalg.norm(near - c, axis=1) <= 15.0 + 1e-6).all()
    assert (_dist_to_sidewalk_edges(world, near) < 1.5).all()


def test_green_forbids_signalized_crossing(world):
    w = _walkers(world, cross_share=1.0)
    w.spawn(60)
    sig = _signalized(world)
    assert sig
    polys = np.stack([world.crosswalks[c].polygon for c in sig])
    ls = _lights(world, LightState.GREEN)
    waited = False
    for _ in range(2000):
        w.step(DT, ls, NO_XY, NO_V, NO_V)
        assert not _in_polys(w.xy, polys).any()
        assert not np.isin(w.crosswalk[w.mode == CROSS], sig).any()
        waited |= bool(np.isin(w.crosswalk[w.mode == WAIT], sig).any())
    assert waited  # someone did want to cross


def test_red_allows_signalized_crossing(world):
    w = _walkers(world, cross_share=1.0)
    w.spawn(60)
    sig = _signalized(world)
    polys = np.stack([world.crosswalks[c].polygon for c in sig])
    ls = _lights(world, LightState.RED)
    seen = False
    for _ in range(1200):
        w.step(DT, ls, NO_XY, NO_V, NO_V)
        if _in_polys(w.xy, polys).any():
            seen = True
            break
    assert seen


def _unsignalized_setup(world):
    sig = set(_signalized(world))
    cw = next(c for c in world.crosswalks if c.id not in sig)
    center = cw.polygon.mean(axis=0)
    lane, s_from = int(cw.lanes[0, 0]), float(cw.lanes[0, 1])
    _, h = world.lanes.pose(np.array([lane]), np.array([s_from]))
    hv = np.array([np.cos(h[0]), np.sin(h[0])])
    veh_xy = (center - 5.0 * hv)[None]
    return cw.id, center, veh_xy, h.astype(float), np.array([8.0])


def test_unsignalized_blocked_by_approaching_vehicle(world):
    cid, center, vxy, vh, vs = _unsignalized_setup(world)
    w = _walkers(world, cross_share=1.0)
    w.spawn(30, near_xy=center, radius_m=15.0)
    ls = _lights(world, LightState.GREEN)
    waited = False
    for _ in range(800):
        w.step(DT, ls, vxy, vh, vs)
        assert not (w.crosswalk[w.mode == CROSS] == cid).any()
        waited |= bool((w.crosswalk[w.mode == WAIT] == cid).any())
    assert waited
    assert not w.crosswalk_busy()[cid]
    # the vehicle leaves: the waiting walkers go
    for _ in range(10):
        w.step(DT, ls, NO_XY, NO_V, NO_V)
    assert (w.crosswalk[w.mode == CROSS] == cid).any()
    assert w.crosswalk_busy()[cid]
    # a vehicle heading away, farther than 8 m and off the polygon, does not block
    w2 = _walkers(world, cross_share=1.0)
    w2.spawn(30, near_xy=center, radius_m=15.0)
    away_xy = center + (center - vxy[0]) / 5.0 * 12.0
    crossed = False
    for _ in range(800):
        w2.step(DT, ls, away_xy[None], vh, vs)
        crossed |= bool((w2.crosswalk[w2.mode == CROSS] == cid).any())
    assert crossed


def test_crosswalk_busy_matches_crossers(world):
    w = _walkers(world, cross_share=1.0)
    w.spawn(60)
    ls = _lights(world, LightState.RED)
    for _ in range(400):
        w.step(DT, ls, NO_XY, NO_V, NO_V)
        busy = w.crosswalk_busy()
        assert busy.shape == (len(world.crosswalks),)
        expect = np.zeros(len(world.crosswalks), bool)
        expect[w.crosswalk[w.mode == CROSS]] = True
        assert (busy == expect).all()
    assert w.crosswalk_busy().any()


@pytest.mark.parametrize("delay", [0.0, 1.3])
def test_script_crossing(world, delay):
    w = _walkers(world)
    w.spawn(5)
    start, end, speed = np.array([10.0, 20.0]), np.array([16.0, 28.0]), 1.25  # 10 m
    pid = w.script_crossing(start, end, speed, delay_s=delay)
    t_arrive = delay + 10.0 / speed
    ls = _lights(world, LightState.GREEN)
    n = round((t_arrive + 2.0) / DT)
    tab = None
    for k in range(1, n + 1):
        w.step(DT, ls, NO_XY, NO_V, NO_V)
        tab = w.table()
        r = tab.row(pid)
        xy, t = tab.xy[r], k * DT
        if t < delay - DT:
            assert np.allclose(xy, start) and tab.speed[r] == 0.0
        travelled = np.linalg.norm(xy - start)
        expect = np.clip((t - delay) * speed, 0.0, 10.0)
        assert abs(travelled - expect) <= speed * DT + 1e-9
        if t > t_arrive + DT:
            assert np.allclose(xy, end) and tab.speed[r] == 0.0
    r = tab.row(pid)
    assert tab.controller[r] == Controller.SCRIPT and tab.role[r] == 1
    assert w.mode[w.id == pid][0] == SCRIPT


def test_table_columns(world):
    w = _walkers(world)
    w.spawn(7)
    t = w.table()
    assert len(t) == 7
    assert (t.kind == ActorKind.PEDESTRIAN).all() and (t.controller == Controller.WALKER).all()
    assert np.allclose(t.length, 0.5) and np.allclose(t.width, 0.5) and np.allclose(t.height, 1.8)
    assert (t.lane == -1).all() and (t.s == 0).all() and (t.role == 0).all()


def _digest(world, seed: int) -> str:
    w = _walkers(world, seed=seed)
    w.spawn(30)
    w.script_crossing(np.array([0.0, 0.0]), np.array([5.0, 0.0]), 1.2, 0.5)
    rng = np.random.default_rng(99)
    vxy = rng.uniform(0, 300, (20, 2))
    vh = rng.uniform(-np.pi, np.pi, 20)
    vs = rng.uniform(0, 10, 20)
    for k in range(500):
        ls = _lights(world, LightState.RED if (k // 100) % 2 else LightState.GREEN)
        w.step(DT, ls, vxy, vh, vs)
    return w.table().digest()


def test_determinism(world):
    assert _digest(world, 3) == _digest(world, 3)
    assert _digest(world, 3) != _digest(world, 4)


def test_maintain(world):
    w = _walkers(world)
    sid = w.script_crossing(np.array([0.0, 0.0]), np.array([5.0, 0.0]), 1.2)
    c0 = world.crosswalks[0].polygon.mean(axis=0)
    w.maintain(c0, 20, 60.0)
    bg = w.mode != SCRIPT
    assert bg.sum() == 20
    d = np.linalg.norm(w.xy[bg] - c0, axis=1)
    assert (d <= 60.0 + 1e-6).all()
    assert (d >= 20.0 - 1e-6).mean() > 0.5  # spawned away from the centre where possible
    old = set(w.id[bg].tolist())
    c1 = world.crosswalks[-1].polygon.mean(axis=0)
    assert np.linalg.norm(c1 - c0) > 150
    w.maintain(c1, 20, 60.0)
    bg = w.mode != SCRIPT
    assert bg.sum() == 20
    assert (np.linalg.norm(w.xy[bg] - c1, axis=1) <= 60.0 + 1e-6).all()
    assert not old & set(w.id[bg].tolist())
    assert sid in w.id  # scripted walkers stay
    w.maintain(c1, 12, 60.0)
    assert (w.mode != SCRIPT).sum() == 12
    w.remove(w.id[:3])
    assert len(w) == 10
