"""Shared pieces of the scenario types: placing actors relative to the route and the trigger,
standing props and parked cars, actor flows, speed overrides and junction look-ups.

Frames as in `sim.geometry`: lateral offset d is positive to the right of travel.
"""

from __future__ import annotations

import numpy as np

from sim.route import Route
from sim.types import BACKGROUND_ROLES, ActorKind, LaneKind, Role

TRAFFIC_LAT_MPS = 1.0  # traffic's lane-change slide speed (TrafficConfig.lat_speed_mps)


def row_of(traffic, aid: int) -> int:
    """Row of traffic actor `aid` (-1 when gone)."""
    hit = np.flatnonzero(traffic.id == aid)
    return int(hit[0]) if len(hit) else -1


def successor_path(lt, lanes: list[int] | np.ndarray) -> list[int]:
    """The leading run of `lanes` (duplicates collapsed) where each lane is a successor of the
    one before (a route's lane changes cut the run)."""
    out: list[int] = []
    for ln in lanes:
        ln = int(ln)
        if out and ln == out[-1]:
            continue
        if out and ln not in lt.successors[out[-1]]:
            break
        out.append(ln)
    return out


def route_path(route: Route, lt, i: int) -> list[int]:
    """Lanes a traffic actor placed at route point `i` drives to follow the route."""
    return successor_path(lt, route.lanes[i: i + 400])


def upstream(lt, lane: int, s: float, back_m: float) -> tuple[list[int], float]:
    """Walk `back_m` m back from (lane, s m) over first predecessors. Returns the lane path that
    leads from there to `lane` and the arc length (m) on its first lane (0 when the map ends)."""
    path, s = [int(lane)], float(s) - back_m
    while s < 0.0:
        pred = [int(p) for p in lt.predecessors[path[0]] if p >= 0 and lt.kind[p] == lt.kind[
            path[0]]]
        if not pred:
            return path, 0.0
        path.insert(0, pred[0])
        s += float(lt.length[pred[0]])
    return path, s


def approach(lt, lane: int, s: float, back_m: float, then: list[int]) -> tuple[list[int], float]:
    """A start `back_m` m before (lane, s m) whose path (at most traffic's K = 3 lanes) runs
    through `lane` and on over `then`; starts nearer when the path would be longer."""
    path, s0 = upstream(lt, lane, s, back_m)
    full = path + [int(x) for x in then]
    if len(full) > 3:
        full, s0 = full[len(full) - 3:], 0.0
    return full, s0


def place_on_route(world, route: Route, i: int, v: float, v_des: float | None = None,
                   role: int = Role.SCENARIO, d: float = 0.0,
                   kind: ActorKind = ActorKind.VEHICLE) -> int:
    """A traffic actor on the route's lane at route point `i`, following the route."""
    lt = world.map.lanes
    return world.traffic.place(route_path(route, lt, i), float(route.s[i]), v, v_des=v_des,
                               kind=kind, role=role, d=d)


def standing(world, kind: ActorKind, xy: np.ndarray, heading: float,
             size: tuple[float, float, float] | None = None) -> int:
    """A scripted actor that stands at `xy` (2,) m facing `heading` rad (a parked car, a
    prop). Returns its id."""
    xy = np.asarray(xy, float)
    ahead = xy + 1e-3 * np.array([np.cos(heading), np.sin(heading)])
    if size is None and kind != ActorKind.STATIC:
        return world.script_crossing(kind, xy, ahead, 0.0)
    return world.scripted.add(kind, xy, ahead, 0.0, world.t, size or (1.0, 1.0, 1.6))


ARRIVED_M = 0.05  # a scripted crosser this close to its end point has arrived


def retire_arrived(world, crossing: dict[int, np.ndarray]) -> None:
    """Remove from the world (and from `crossing`: actor id -> end point (2,) m) the crossers
    made by `World.script_crossing` that have reached their end point, as the leaderboard's
    crossing scenarios destroy theirs once across (KeepVelocity, then ActorDestroy): left
    standing where the crossing ends, at the road's edge, a crosser would hold traffic that
    does not move off beside a pedestrian."""
    if not crossing:
        return
    tab = world.actors()
    done = []
    for aid, end in crossing.items():
        row = np.flatnonzero(tab.id == aid)
        if len(row) == 0 or np.hypot(*(tab.xy[row[0]] - end)) < ARRIVED_M:
            done.append(aid)
    if done:
        world.walkers.remove(done)
        world.scripted.remove(done)
        for aid in done:
            del crossing[aid]


def side_lane(world_map, lane: int, side: str, kinds: tuple[int, ...] = (LaneKind.DRIVING,)
              ) -> int:
    """The nearest same-direction lane on `side` ('left' / 'right') of `lane` whose kind is in
    `kinds` (walking over lanes of other kinds, by the road's lane groups), -1 when none."""
    lt = world_map.lanes
    for group in world_map.roads[int(lt.road[lane])].groups:
        if lane in group:
            k = group.index(lane)
            others = group[k + 1:] if side == "right" else group[:k][::-1]
            return next((int(x) for x in others if lt.kind[x] in kinds), -1)
    return -1


def road_traffic_ahead(world, route: Route, i0: int, i1: int, radius_m: float) -> list[int]:
    """Ids of the background vehicles (roles 0 and 3) ahead of route point `i0` and within
    `radius_m` m of it, on the driving lanes of the road the route follows from `i0` to `i1`:
    its lanes there and the same-direction driving lanes beside them (what the leaderboard's
    background activity keeps as its road lanes). Ahead: in front of the route point along the
    route's heading there."""
    lt, tr = world.map.lanes, world.traffic
    lanes: set[int] = set()
    for ln in np.unique(route.lanes[i0: i1 + 1]).tolist():
        road = int(lt.road[ln])
        groups = world.map.roads[road].groups if road >= 0 else ()
        group = next((g for g in groups if ln in g), (ln,))
        lanes.update(int(x) for x in group if lt.kind[x] == LaneKind.DRIVING)
    rel = tr.xy - route.points[i0]
    h = float(route.heading[i0])
    ahead = rel[:, 0] * np.cos(h) + rel[:, 1] * np.sin(h) > 0.0
    keep = ahead & (np.hypot(rel[:, 0], rel[:, 1]) <= radius_m) & np.isin(tr.lane, list(lanes))
    keep &= np.isin(tr.role, BACKGROUND_ROLES) & (tr.kind == ActorKind.VEHICLE)
    return [int(a) for a in tr.id[keep]]


def lane_offset(lt, lane: int, s: float, other: int) -> float:
    """Lateral offset (m, right positive) of lane `other` from `lane` at arc length s."""
    xy, h = lt.pose(np.array([lane]), np.array([s]))
    k = lt.start[other] + np.arange(lt.count[other])
    j = int(np.argmin(np.sum((lt.points[k] - xy[0]) ** 2, axis=1)))
    rel = lt.points[k[j]] - xy[0]
    return float(-rel[0] * np.sin(h[0]) + rel[1] * np.cos(h[0]))


def brake_to(traffic, aid: int, target_mps: float, decel_mps2: float, dt: float) -> float:
    """Override a traffic actor's speed one step towards `target_mps` at `decel_mps2` (its
    IDM keeps running, so call every step while the override should hold). Returns the new
    speed (m/s); nan when the actor is gone."""
    r = row_of(traffic, aid)
    if r < 0:
        return float("nan")
    v = max(float(traffic.v[r]) - decel_mps2 * dt, target_mps)
    traffic.override(aid, v=v)
    return v


def pin_offset(traffic, aid: int, d: float) -> None:
    """Hold a traffic actor at lateral offset `d` (m, right positive) from its lane centre (the
    lane-change slide pulls it back by `TRAFFIC_LAT_MPS * dt` per step; call every step)."""
    traffic.override(aid, d=d)


# ---- junctions ------------------------------------------------------------------------------
def next_connector(route: Route, lt, i0: int) -> tuple[int, int]:
    """The first junction connector on the route from point `i0`: (route index where it
    starts, connector lane); (-1, -1) when none."""
    jn = lt.junction[route.lanes[i0:]]
    hit = np.flatnonzero(jn >= 0)
    if len(hit) == 0:
        return -1, -1
    i = i0 + int(hit[0])
    return i, int(route.lanes[i])


def entry_of(lt, conn: int) -> int:
    return int(lt.predecessors[conn, 0])


def exit_of(lt, conn: int) -> int:
    return int(lt.successors[conn, 0])


def junction_connectors(world_map, conn: int, kinds: tuple[int, ...] = (LaneKind.DRIVING,)
                        ) -> list[int]:
    """The other connectors of `conn`'s junction whose kind is in `kinds`."""
    j = world_map.lanes.junction[conn]
    return [int(c) for c in world_map.junctions[j].connectors
            if c != conn and world_map.lanes.kind[c] in kinds]


def crossing_connector(world_map, conn: int, turn: int | None = None,
                       kinds: tuple[int, ...] = (LaneKind.DRIVING,), into_exit: bool = False,
                       oncoming: bool | None = None) -> int:
    """A connector of the same junction that conflicts with `conn` (crosses or merges): with
    `into_exit`, one that ends on `conn`'s exit lane; with `oncoming`, one whose entry faces
    `conn`'s entry (within 45 degrees of opposite) or not; with `turn`, preferring that turn.
    -1 when none."""
    lt = world_map.lanes
    ex = exit_of(lt, conn)
    e0 = entry_of(lt, conn)
    h0 = lt.point_heading[lt.start[e0] + lt.count[e0] - 1]
    cands = []
    for c in junction_connectors(world_map, conn, kinds):
        if entry_of(lt, c) == e0:
            continue
        if into_exit != (exit_of(lt, c) == ex):
            continue
        if not into_exit and not lt.conflict[conn, c]:
            continue
        e = entry_of(lt, c)
        h = lt.point_heading[lt.start[e] + lt.count[e] - 1]
        opp = abs((h - h0 + np.pi) % (2 * np.pi) - np.pi) > 0.75 * np.pi
        if oncoming is not None and opp != oncoming:
            continue
        cands.append((0 if turn is None or lt.turn[c] == turn else 1, c))
    return min(cands)[1] if cands else -1


def junction_lights(world_map, junction_id: int) -> list[int]:
    return [x.id for x in world_map.lights if x.junction_id == junction_id]


class ActorFlow:
    """A stream of traffic actors (role 1) entering at a source: a new one starts there when
    the last one has moved a gap drawn uniformly from `gap_m` (from, to) m away from it.

    path / s: the source lane path and arc length (m); speed_mps: start and desired speed
    (traffic caps it by each lane's limit); sink_m: actors this far (straight line) from the
    source are removed. `spawned` lists (id, t s, gap m drawn before it) per new actor. As
    scenario_runner's ActorSource, a new actor waits while a vehicle or cyclist (the ego
    included) is within `clear_m` m of the source: it would appear inside it.
    """

    def __init__(self, path: list[int], s: float, speed_mps: float,
                 gap_m: tuple[float, float], rng: np.random.Generator,
                 kind: ActorKind = ActorKind.VEHICLE, sink_m: float = 200.0,
                 clear_m: float = 7.0):
        self.path, self.s, self.speed = [int(x) for x in path], float(s), float(speed_mps)
        lo, hi = (float(x) for x in gap_m)
        if not 0 < lo <= hi:
            raise ValueError(f"flow gap interval ({lo}, {hi}) m must satisfy 0 < from <= to")
        self.gap = (lo, hi)
        self.rng, self.kind, self.sink, self.clear = rng, kind, float(sink_m), float(clear_m)
        self.ids: list[int] = []
        self.spawned: list[tuple[int, float, float]] = []
        self.next_gap = 0.0
        self.active = True
        self.source_xy: np.ndarray | None = None

    def tick(self, world) -> None:
        tr = world.traffic
        if self.source_xy is None:
            self.source_xy = world.map.lanes.pose(np.array([self.path[0]]),
                                                  np.array([self.s]))[0][0]
        alive = np.isin(self.ids, tr.id)
        self.ids = [a for a, ok in zip(self.ids, alive, strict=True) if ok]
        far = [a for a in self.ids
               if np.hypot(*(tr.xy[row_of(tr, a)] - self.source_xy)) > self.sink]
        if far:
            tr.remove(np.array(far))
            self.ids = [a for a in self.ids if a not in far]
        if not self.active:
            return
        if self.ids:
            last = row_of(tr, self.ids[-1])
            if np.hypot(*(tr.xy[last] - self.source_xy)) < self.next_gap:
                return
        a = world.actors()
        near = np.hypot(*(a.xy - self.source_xy).T) < self.clear
        if (near & (a.kind != ActorKind.PEDESTRIAN)).any():
            return
        v = min(self.speed, float(tr.lane_vmax[self.path[0]]))
        aid = tr.place(self.path, self.s, v, v_des=self.speed, kind=self.kind, role=Role.SCENARIO)
        self.spawned.append((aid, float(world.t), self.next_gap))
        self.ids.append(aid)
        self.next_gap = float(self.rng.uniform(*self.gap))


def interval(value, name: str) -> tuple[float, float]:
    """A (from, to) parameter given as a pair or a {'from', 'to'} dict."""
    if isinstance(value, dict):
        value = (value["from"], value["to"])
    try:
        lo, hi = (float(x) for x in value)
    except (TypeError, ValueError):
        raise ValueError(f"parameter {name!r} = {value!r} must be a (from, to) pair") from None
    return lo, hi
